"""Plain Gymnasium environments for the fast collectors, and what a config check needs to know of a task.

Only Gymnasium and NumPy are imported here: ``train.py`` checks a command line with
:func:`describe` before any run starts, and must not wait for torch to do so. The
DeepMind Control Suite's tasks (:mod:`~torchrl_delight.study.envs.dmc`) are registered
here by name only: dm_control is imported when one is made, and :func:`describe`
answers for them from a table.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import OrderEnforcing, TimeLimit

from torchrl_delight.study.envs import dmc

dmc.register()


def make_gym_env(env_id: str) -> gym.Env:
    # The passive checker validates every step; the fast path does not need it.
    return gym.make(env_id, disable_env_checker=True)


def describe(env_id: str) -> dict:
    """What the study needs to know of a task: observation size, step cap and action space.

    ``n_actions`` is the number of a discrete task's actions (None for a continuous
    one); a continuous (``Box``) task has ``action_size`` and its bounds
    ``action_low`` / ``action_high`` (lists; ``action_size`` is None for a discrete task).
    A DeepMind Control Suite task is described from its table (no dm_control import).
    """
    known = dmc.describe_task(env_id)
    if known is not None:
        return known
    env = gym.make(env_id)
    try:
        space = env.action_space
        discrete = isinstance(space, gym.spaces.Discrete)
        box = isinstance(space, gym.spaces.Box)
        return {
            "observation_size": int(np.prod(env.observation_space.shape)),
            "n_actions": int(space.n) if discrete else None,
            "action_size": int(np.prod(space.shape)) if box else None,
            "action_low": space.low.reshape(-1).astype(float).tolist() if box else None,
            "action_high": space.high.reshape(-1).astype(float).tolist() if box else None,
            "max_episode_steps": env.spec.max_episode_steps,
        }
    finally:
        env.close()


def needs_mujoco(env_id: str) -> bool:
    """Whether Gymnasium makes ``env_id`` with MuJoCo (the ``mujoco`` extra), read from its registry only."""
    spec = gym.envs.registry.get(env_id)
    entry_point = spec.entry_point if spec is not None else ""
    return isinstance(entry_point, str) and entry_point.startswith("gymnasium.envs.mujoco")


def needs_dmc(env_id: str) -> bool:
    """Whether ``env_id`` is a DeepMind Control Suite task (the ``dmc`` extra), read from Gymnasium's registry only."""
    return dmc.is_dmc(env_id)


def env_rng_state(env: gym.Env) -> dict:
    """The random stream the env's next reset draws from, as plain values (an env's own
    ``rng_state`` where it has one, e.g. a suite task's; Gymnasium's ``np_random`` otherwise)."""
    unwrapped = env.unwrapped
    own = getattr(unwrapped, "rng_state", None)
    return own() if own is not None else unwrapped.np_random.bit_generator.state


def set_env_rng_state(env: gym.Env, state: dict) -> None:
    unwrapped = env.unwrapped
    own = getattr(unwrapped, "set_rng_state", None)
    if own is not None:
        own(state)
    else:
        unwrapped.np_random.bit_generator.state = state


def env_episode_state(env: gym.Env) -> dict | None:
    """The episode in progress as plain values, where the env can keep one (a suite task), else None.

    With its random stream (:func:`env_rng_state`) it is everything a checkpoint needs
    to continue the episode exactly (:func:`set_env_episode_state`)."""
    own = getattr(env.unwrapped, "episode_state", None)
    return own() if own is not None else None


def set_env_episode_state(env: gym.Env, state: dict) -> np.ndarray:
    """Continue the episode ``state`` holds (from :func:`env_episode_state`); returns its current observation.

    The env's wrappers are brought along: a ``TimeLimit`` counts the episode's steps
    so far, an ``OrderEnforcing`` takes it as reset."""
    own = getattr(env.unwrapped, "set_episode_state", None)
    if own is None:
        raise ValueError(f"{env.spec.id if env.spec else env} cannot continue an episode in progress")
    observation = own(state)
    wrapper = env
    while isinstance(wrapper, gym.Wrapper):
        if isinstance(wrapper, TimeLimit):
            wrapper._elapsed_steps = len(state["actions"])
        elif isinstance(wrapper, OrderEnforcing):
            wrapper._has_reset = True
        wrapper = wrapper.env
    return observation


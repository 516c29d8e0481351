"""Plain Gymnasium environments for the fast collectors, and what a config check needs to know of a task.

Only Gymnasium and NumPy are imported here: ``train.py`` checks a command line with
:func:`describe` before any run starts, and must not wait for torch to do so.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np


def make_gym_env(env_id: str) -> gym.Env:
    # The passive checker validates every step; the fast path does not need it.
    return gym.make(env_id, disable_env_checker=True)


def describe(env_id: str) -> dict:
    """What the study needs to know of a task: observation size, step cap and action space.

    ``n_actions`` is the number of a discrete task's actions (None for a continuous
    one); a continuous (``Box``) task has ``action_size`` and its bounds
    ``action_low`` / ``action_high`` (lists; ``action_size`` is None for a discrete task).
    """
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


def env_rng_state(env: gym.Env) -> dict:
    return env.unwrapped.np_random.bit_generator.state


def set_env_rng_state(env: gym.Env, state: dict) -> None:
    env.unwrapped.np_random.bit_generator.state = state


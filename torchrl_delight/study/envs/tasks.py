"""Plain Gymnasium environments for the fast collectors, and what a config check needs to know of a task.

Only Gymnasium and NumPy are imported here: ``train.py`` checks a command line with
:func:`describe` before any run starts, and must not wait for torch to do so. The
DeepMind Control Suite's tasks (:mod:`~torchrl_delight.study.envs.dmc`) are registered
here by name only: dm_control is imported when one is made, and :func:`describe`
answers for them from a table. So are the study's own TorchRL tasks (:data:`OWN_TASKS`:
the digits bandit, :mod:`~torchrl_delight.study.envs.digits`, and token reversal,
:mod:`~torchrl_delight.study.envs.reversal`), whose parameters are checked here too
(:func:`check_task_params`), for the command line and the environments alike; this module
imports neither (the actor-learner loop makes them).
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


# The study's own tasks (TorchRL environments, not Gymnasium's): env.id -> its parameters'
# defaults, as the environment's constructor takes them (conf/env/digits.yaml, reverse.yaml).
OWN_TASKS = {
    "digits": {"batch": 100},
    "reverse": {"prompts": 10, "samples": 10, "length": 10, "vocab": 2, "kappa": 0.0},
}
DIGITS_PIXELS = 64   # scikit-learn's load_digits: 8x8 images ...
DIGITS_CLASSES = 10  # ... of the digits 0-9


def is_own_task(env_id: str) -> bool:
    """Whether ``env_id`` is one of the study's own TorchRL tasks (:data:`OWN_TASKS`), not a Gymnasium id."""
    return env_id in OWN_TASKS


def _integer(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def check_task_params(env_id: str, **params) -> dict:
    """An own task's parameters (:data:`OWN_TASKS`' defaults for those not given), checked:
    a ``ValueError`` of one line naming the first bad value and what is allowed."""
    defaults = OWN_TASKS[env_id]
    unknown = sorted(set(params) - set(defaults))
    if unknown:
        raise ValueError(f"env.{unknown[0]} is not a parameter of env.id={env_id!r}: its parameters are {', '.join(defaults)}")
    values = {**defaults, **params}
    for key, value in values.items():
        if key == "kappa":
            if not (isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and np.isfinite(value) and value <= 1):
                raise ValueError(f"env.kappa={value!r} is not allowed: must be a finite number <= 1 (0: reward for an exact reversal only)")
        elif key == "vocab":
            if not (_integer(value) and value >= 2):
                raise ValueError(f"env.vocab={value!r} is not allowed: must be an integer >= 2")
        elif not (_integer(value) and value > 0):
            raise ValueError(f"env.{key}={value!r} is not allowed: must be a positive integer")
    return values


def task_params(env) -> dict:
    """The parameters of an own task that its config ``env`` (conf/env/digits.yaml, reverse.yaml, as
    composed) sets, as :func:`describe` and the task's environment take them."""
    return {key: env[key] for key in OWN_TASKS[env["id"]] if key in env}


def _describe_own(env_id: str, params: dict) -> dict:
    """:func:`describe` of an own task. Besides the keys every task has (the observation size
    counts the policy's inputs, ``n_actions`` the choices of one action), its batch
    (``batch_size``: the env's, rows stepped at once), ``observation_shapes`` and
    ``action_shape`` (one row's), and ``tokens``: whether an action is a sequence of tokens."""
    values = check_task_params(env_id, **params)
    common = {"action_size": None, "action_low": None, "action_high": None, "max_episode_steps": 1}
    if env_id == "digits":
        return {
            **common, "observation_size": DIGITS_PIXELS, "n_actions": DIGITS_CLASSES, "batch_size": values["batch"],
            "observation_shapes": {"observation": [DIGITS_PIXELS], "label": []}, "action_shape": [], "tokens": False,
        }
    length = values["length"]
    return {
        **common, "observation_size": length, "n_actions": values["vocab"], "batch_size": values["prompts"] * values["samples"],
        "observation_shapes": {"prompt": [length], "group": []}, "action_shape": [length], "tokens": True,
    }


def describe(env_id: str, **params) -> dict:
    """What the study needs to know of a task: observation size, step cap and action space.

    ``n_actions`` is the number of a discrete task's actions (None for a continuous
    one); a continuous (``Box``) task has ``action_size`` and its bounds
    ``action_low`` / ``action_high`` (lists; ``action_size`` is None for a discrete task).
    A DeepMind Control Suite task is described from its table (no dm_control import).
    The study's own tasks (:data:`OWN_TASKS`) take their parameters (``params``, e.g.
    ``describe("reverse", length=4, vocab=2)``; the defaults otherwise) and answer
    with a few keys more: a token reversal's observation is its prompt of ``length``
    tokens and its action an answer of ``length`` tokens, each one of ``vocab``
    (``n_actions``).

    >>> describe("reverse", length=4)["action_shape"]
    [4]
    >>> describe("digits")["n_actions"]
    10
    """
    if is_own_task(env_id):
        return _describe_own(env_id, params)
    if params:
        raise ValueError(f"env.id={env_id!r} takes no parameters (given: {', '.join(sorted(params))})")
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


def describe_env(env) -> dict:
    """:func:`describe` of the task a composed config ``env`` names, with an own task's parameters as it sets them."""
    return describe(env["id"], **(task_params(env) if is_own_task(env["id"]) else {}))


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


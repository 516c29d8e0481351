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
    """Observation size, number of actions (None if not discrete) and step cap of a task."""
    env = gym.make(env_id)
    try:
        space = env.action_space
        return {
            "observation_size": int(np.prod(env.observation_space.shape)),
            "n_actions": int(space.n) if isinstance(space, gym.spaces.Discrete) else None,
            "max_episode_steps": env.spec.max_episode_steps,
        }
    finally:
        env.close()


def env_rng_state(env: gym.Env) -> dict:
    return env.unwrapped.np_random.bit_generator.state


def set_env_rng_state(env: gym.Env, state: dict) -> None:
    env.unwrapped.np_random.bit_generator.state = state


"""Environments: plain Gymnasium for the fast path, and the study's MountainCar reward
shaping as one function (its TorchRL transform is in :mod:`torchrl_delight.transforms`).

Only Gymnasium and NumPy are imported here: ``train.py`` checks a command line with
:func:`describe` before any run starts, and must not wait for torch to do so.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

# The study's section 4.4 variants; "none" leaves the task's reward as it is.
REWARD_SHAPINGS = ("none", "speed", "speed_height", "speed_height_goal")
GOAL_BONUS = 100.0


def terrain_height(x):
    """MountainCar's height profile rescaled to [0.1, 1]: ``0.45 sin(3x) + 0.55``."""
    # A tensor (the TorchRL transform) has its own sin; floats and arrays use NumPy's.
    angle = 3 * x
    return 0.45 * (angle.sin() if hasattr(angle, "sin") else np.sin(angle)) + 0.55


def shaped_reward(variant: str, reward, next_observation, terminated):
    """The reward a MountainCar agent learns from under ``variant``.

    ``next_observation[..., 0]`` is the position ``x`` and ``[..., 1]`` the velocity
    ``v`` after the step; ``terminated`` is true when the car reached the goal.
    Works on floats/numpy arrays (fast path) and tensors (TorchRL transform).
    """
    if variant == "none":
        return reward
    x, speed = next_observation[..., 0], abs(next_observation[..., 1])
    if variant == "speed":
        return speed
    if variant == "speed_height":
        return speed + terrain_height(x)
    if variant == "speed_height_goal":
        return 10 * speed + terrain_height(x) - 1 + GOAL_BONUS * terminated
    raise ValueError(f"reward_shaping must be one of {', '.join(REWARD_SHAPINGS)}; got {variant!r}")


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


__all__ = ["REWARD_SHAPINGS", "describe", "make_gym_env", "shaped_reward", "terrain_height"]

"""The study's MountainCar reward shaping (its section 4.4), as one function for every path.

Works on floats and NumPy arrays (the fast collectors) and on tensors (the TorchRL
transform in :mod:`torchrl_delight.study.envs.transforms`).
"""

from __future__ import annotations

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

"""The study's environments: Gymnasium tasks (the DeepMind Control Suite's among them), the MountainCar
reward shaping and its TorchRL transform.

This package's own namespace imports no torch (the command-line check uses it); the
TorchRL transform lives in :mod:`torchrl_delight.study.envs.transforms`.
"""

from torchrl_delight.study.envs.tasks import (
    describe, env_episode_state, env_rng_state, make_gym_env, needs_dmc, needs_mujoco, set_env_episode_state, set_env_rng_state,
)
from torchrl_delight.study.envs.shaping import GOAL_BONUS, REWARD_SHAPINGS, shaped_reward, terrain_height

__all__ = [
    "GOAL_BONUS", "REWARD_SHAPINGS", "describe", "env_episode_state", "env_rng_state", "make_gym_env", "needs_dmc",
    "needs_mujoco", "set_env_episode_state", "set_env_rng_state", "shaped_reward", "terrain_height",
]

"""The study's environments: Gymnasium tasks (the DeepMind Control Suite's among them), the MountainCar
reward shaping and its TorchRL transform, and the study's own TorchRL tasks.

This package's own namespace imports no torch (the command-line check uses it); the
TorchRL transform lives in :mod:`torchrl_delight.study.envs.transforms`, the digits
bandit in :mod:`~torchrl_delight.study.envs.digits` and token reversal in
:mod:`~torchrl_delight.study.envs.reversal` (its transformer policy in
:mod:`torchrl_delight.study.transformer`).
"""

from torchrl_delight.study.envs.tasks import (
    OWN_TASKS, check_task_params, describe, describe_env, env_episode_state, env_rng_state, is_own_task, make_gym_env,
    needs_dmc, needs_mujoco, set_env_episode_state, set_env_rng_state, task_params,
)
from torchrl_delight.study.envs.shaping import GOAL_BONUS, REWARD_SHAPINGS, shaped_reward, terrain_height

__all__ = [
    "GOAL_BONUS", "OWN_TASKS", "REWARD_SHAPINGS", "check_task_params", "describe", "describe_env", "env_episode_state", "env_rng_state",
    "is_own_task", "make_gym_env", "needs_dmc", "needs_mujoco", "set_env_episode_state",
    "set_env_rng_state", "shaped_reward", "task_params", "terrain_height",
]

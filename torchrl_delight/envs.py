"""Environments: plain Gymnasium for the fast path, TorchRL's GymEnv for ``collector=torchrl``,
and the study's MountainCar reward shaping, one function shared by both."""

from __future__ import annotations


import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Unbounded
from torchrl.envs import GymEnv, Transform, TransformedEnv

# The study's section 4.4 variants; "none" leaves the task's reward as it is.
REWARD_SHAPINGS = ("none", "speed", "speed_height", "speed_height_goal")
GOAL_BONUS = 100.0


def terrain_height(x):
    """MountainCar's height profile rescaled to [0.1, 1]: ``0.45 sin(3x) + 0.55``."""
    sin = torch.sin if isinstance(x, torch.Tensor) else np.sin
    return 0.45 * sin(3 * x) + 0.55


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


class RewardShaping(Transform):
    """:func:`shaped_reward` as a TorchRL transform; the task's reward is kept as ``true_reward``."""

    def __init__(self, variant: str):
        if variant not in REWARD_SHAPINGS:
            raise ValueError(f"reward_shaping must be one of {', '.join(REWARD_SHAPINGS)}; got {variant!r}")
        super().__init__(in_keys=["reward"], out_keys=["reward"])
        self.variant = variant

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        reward = next_tensordict.get("reward")
        next_tensordict.set("true_reward", reward.clone())
        observation = next_tensordict.get("observation")
        terminated = next_tensordict.get("terminated").to(reward.dtype)
        shaped = shaped_reward(self.variant, reward.squeeze(-1), observation, terminated.squeeze(-1))
        next_tensordict.set("reward", shaped.unsqueeze(-1).to(reward.dtype))
        return next_tensordict

    def transform_observation_spec(self, observation_spec):
        return observation_spec

    def transform_reward_spec(self, reward_spec):
        return reward_spec

    def transform_output_spec(self, output_spec):
        output_spec = super().transform_output_spec(output_spec)
        reward_spec = output_spec["full_reward_spec"]["reward"]
        # A reward entry, so step_mdp does not carry it into the next step's root.
        output_spec["full_reward_spec"]["true_reward"] = Unbounded(
            shape=reward_spec.shape, dtype=reward_spec.dtype, device=reward_spec.device
        )
        return output_spec


def make_gym_env(env_id: str) -> gym.Env:
    # The passive checker validates every step; the fast path does not need it.
    return gym.make(env_id, disable_env_checker=True)


def make_torchrl_env(env_id: str, reward_shaping: str = "none") -> TransformedEnv:
    env = GymEnv(env_id, categorical_action_encoding=True)
    return TransformedEnv(env, RewardShaping(reward_shaping))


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


__all__ = [
    "REWARD_SHAPINGS",
    "RewardShaping",
    "describe",
    "make_gym_env",
    "make_torchrl_env",
    "shaped_reward",
    "terrain_height",
]

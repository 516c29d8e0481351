"""The study's MountainCar reward shaping as a TorchRL transform, for ``collector=torchrl``."""

from __future__ import annotations

from tensordict import TensorDictBase
from torchrl.data import Unbounded
from torchrl.envs import GymEnv, Transform, TransformedEnv

from torchrl_delight.study.envs import REWARD_SHAPINGS, shaped_reward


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


def make_torchrl_env(env_id: str, reward_shaping: str = "none") -> TransformedEnv:
    env = GymEnv(env_id, categorical_action_encoding=True)
    return TransformedEnv(env, RewardShaping(reward_shaping))

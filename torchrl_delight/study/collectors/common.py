"""What both kinds of collection share: episode statistics and a seeded TorchRL environment."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from gymnasium.utils import seeding as gym_seeding
from tensordict import TensorDictBase

from torchrl_delight.study.envs.transforms import make_torchrl_env


@dataclass
class EpisodeStats:
    true_return: float
    shaped_return: float
    length: int


def episode_stats(batch: TensorDictBase) -> list[EpisodeStats]:
    """Per-episode returns and lengths of a batch of whole episodes, in order."""
    traj_ids = batch.get(("collector", "traj_ids"))
    _, lengths = torch.unique_consecutive(traj_ids, return_counts=True)
    true = batch.get(("next", "true_reward")).squeeze(-1).split(lengths.tolist())
    shaped = batch.get(("next", "reward")).squeeze(-1).split(lengths.tolist())
    return [
        EpisodeStats(float(t.sum()), float(s.sum()), int(n)) for t, s, n in zip(true, shaped, lengths.tolist())
    ]


def seeded_torchrl_env(env_id: str, reward_shaping: str, seed: int):
    """A TorchRL env whose first reset (the Collector's) is Gymnasium's ``reset(seed=seed)``.

    ``set_seed`` resets the env once itself, so the Collector's own reset would be a
    second episode start; re-seeding the Gymnasium RNG afterwards (through Gymnasium's
    ``np_random`` setter on the unwrapped env, which TorchRL's ``GymEnv`` hands on as an
    attribute of the env it wraps) makes both paths start from the same state.
    """
    env = make_torchrl_env(env_id, reward_shaping)
    env.set_seed(seed)
    env.base_env.unwrapped.np_random, _ = gym_seeding.np_random(seed)
    return env

"""Collection for the study's training loops: whole episodes (policy gradient) and transitions (DQN)."""

from torchrl_delight.study.collectors.actions import CategoricalActions, TanhNormalActions
from torchrl_delight.study.collectors.common import EpisodeStats, episode_stats, seeded_torchrl_env
from torchrl_delight.study.collectors.episodes import ENV_SEED_STRIDE, FastEpisodeCollector, TorchRLEpisodeCollector
from torchrl_delight.study.collectors.transitions import (
    EpsilonGreedy,
    EpsilonGreedyModule,
    FastTransitionRunner,
    TorchRLTransitionRunner,
)

__all__ = [
    "CategoricalActions", "ENV_SEED_STRIDE", "TanhNormalActions", "EpisodeStats", "EpsilonGreedy", "EpsilonGreedyModule", "FastEpisodeCollector",
    "FastTransitionRunner", "TorchRLEpisodeCollector", "TorchRLTransitionRunner", "episode_stats",
    "seeded_torchrl_env",
]

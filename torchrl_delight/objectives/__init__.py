"""The delight-gated TorchRL losses: drop-in subclasses of ``ReinforceLoss`` and ``DQNLoss``."""

from torchrl_delight.objectives.dqn import DelightDQNLoss
from torchrl_delight.objectives.reinforce import DelightReinforceLoss

__all__ = ["DelightDQNLoss", "DelightReinforceLoss"]

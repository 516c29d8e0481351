"""Delight-gated losses for TorchRL (Osband 2026, "Delightful Policy Gradient")."""

from torchrl_delight.dqn import DelightDQNLoss
from torchrl_delight.gate import (
    GATE_KINDS,
    check_gate_arguments,
    delight,
    delight_gate,
    gate_diagnostics,
    surprisal,
)
from torchrl_delight.reinforce import DelightReinforceLoss

__all__ = [
    "DelightDQNLoss",
    "DelightReinforceLoss",
    "GATE_KINDS",
    "check_gate_arguments",
    "delight",
    "delight_gate",
    "gate_diagnostics",
    "surprisal",
]
__version__ = "0.1.0"

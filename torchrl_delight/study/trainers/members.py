"""One member's share of a population's state, checkpointed in its own run directory."""

from __future__ import annotations

import torch


class MemberState:
    """Member ``k``'s slices of the stacked parameters, its optimizer state and its collector's state.

    A :class:`~torchrl_delight.study.trainers.runbook.RunBook` part: ``state_dict`` is
    what member k's checkpoint holds (tensors and plain containers), and
    ``load_state_dict`` writes it back into the population's tensors in place.
    """

    def __init__(self, k: int, params: list[torch.Tensor], optimizer, collector):
        self.k, self.params, self.optimizer, self.collector = k, params, optimizer, collector

    def state_dict(self) -> dict:
        return {
            "params": [p.detach()[self.k].clone() for p in self.params],
            "optimizer": self.optimizer.member_state(self.k),
            "collector": self.collector.member_state(self.k),
        }

    def load_state_dict(self, state: dict) -> None:
        with torch.no_grad():
            for param, value in zip(self.params, state["params"]):
                param[self.k].copy_(value)
        self.optimizer.load_member_state(self.k, state["optimizer"])
        self.collector.load_member_state(self.k, state["collector"])

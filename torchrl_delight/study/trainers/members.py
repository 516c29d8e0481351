"""One member's share of a population's state, checkpointed in its own run directory."""

from __future__ import annotations

import torch


class MemberState:
    """Member ``k``'s slices of the stacked tensors, its optimizer state and its parts' states.

    A :class:`~torchrl_delight.study.trainers.runbook.RunBook` part: ``state_dict`` is
    what member k's checkpoint holds (tensors and plain containers), and
    ``load_state_dict`` writes it back into the population's tensors in place.
    ``tensors`` are ``[K, ...]`` tensors (parameters, target copies); ``parts`` are
    objects with ``member_state(k)`` and ``load_member_state(k, state)`` (the collector,
    a replay buffer, a policy's random streams), saved by name.
    """

    def __init__(self, k: int, tensors: list[torch.Tensor], optimizer, **parts):
        self.k, self.tensors, self.optimizer, self.parts = k, tensors, optimizer, parts

    def state_dict(self) -> dict:
        return {
            "params": [t.detach()[self.k].clone() for t in self.tensors],
            "optimizer": self.optimizer.member_state(self.k),
            **{name: part.member_state(self.k) for name, part in self.parts.items()},
        }

    def load_state_dict(self, state: dict) -> None:
        """Raises ValueError, before writing anything, if the saved tensors are not this population's shapes."""
        params = state["params"]
        shapes = [tuple(t.shape[1:]) for t in self.tensors]
        saved = [tuple(value.shape) for value in params]
        if saved != shapes:
            raise ValueError(
                f"its parameters have shapes {saved}, this run's network {shapes}: "
                "written by another version of train.py or for another network"
            )
        with torch.no_grad():
            for tensor, value in zip(self.tensors, state["params"]):
                tensor[self.k].copy_(value)
        self.optimizer.load_member_state(self.k, state["optimizer"])
        for name, part in self.parts.items():
            part.load_member_state(self.k, state[name])

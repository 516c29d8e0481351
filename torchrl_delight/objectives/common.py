"""What both delight losses share: their gate settings, checked on every change."""

from __future__ import annotations

import torch
from tensordict import TensorDict

from torchrl_delight.gate import apply_gate, check_gate_arguments

DIAGNOSTIC_KEYS = ("gate_mean", "gate_kept_fraction", "delight_mean", "surprisal_mean", "entropy")


class GateSettings:
    """Mixin for a TorchRL loss: ``eta``, ``gate``, ``threshold`` and ``diagnostics`` as validated attributes.

    They are plain attributes, not buffers, so ``loss.eta = 0.5`` takes effect on
    the next forward without rebuilding the module or its optimizer.

    A loss names its output's keys in two class attributes, ``loss_keys`` (always
    there) and ``diagnostic_keys`` (there while ``diagnostics`` is true); ``out_keys``
    follows the switch.
    """

    loss_keys: tuple[str, ...] = ()
    diagnostic_keys: tuple[str, ...] = ()

    def _init_gate(self, eta, gate, threshold, diagnostics=True) -> None:
        check_gate_arguments(eta=eta, gate=gate, threshold=threshold)
        self._eta, self._gate, self._threshold = float(eta), gate, float(threshold)
        self.diagnostics = diagnostics

    @property
    def out_keys(self) -> list[str]:
        return [*self.loss_keys, *(self.diagnostic_keys if self._diagnostics else ())]

    @property
    def diagnostics(self) -> bool:
        """Whether forward also returns the detached diagnostics (a few small reductions per call)."""
        return self._diagnostics

    @diagnostics.setter
    def diagnostics(self, value) -> None:
        if not isinstance(value, bool):
            raise ValueError(f"diagnostics must be True or False, got {value!r}")
        self._diagnostics = value

    @property
    def eta(self) -> float:
        return self._eta

    @eta.setter
    def eta(self, value) -> None:
        check_gate_arguments(eta=value)
        self._eta = float(value)

    @property
    def gate(self) -> str:
        return self._gate

    @gate.setter
    def gate(self, value) -> None:
        check_gate_arguments(gate=value)
        self._gate = value

    @property
    def threshold(self) -> float:
        return self._threshold

    @threshold.setter
    def threshold(self, value) -> None:
        check_gate_arguments(threshold=value)
        self._threshold = float(value)

    def gate_weight(self, chi: torch.Tensor) -> torch.Tensor:
        """The detached gate for delight ``chi`` under this loss's settings."""
        return apply_gate(chi, self._eta, self._gate, self._threshold)


def loss_output(values: dict[str, torch.Tensor]) -> TensorDict:
    """A loss's output: a TensorDict with an empty batch size, built without per-entry checks.

    Every entry is a tensor the loss made itself, so there is nothing to check; the
    checked constructor costs a few microseconds per update, a few percent of a
    small DQN step.
    """
    return TensorDict._new_unsafe(values, batch_size=torch.Size([]))

"""What both delight losses share: their gate settings, checked on every change."""

from __future__ import annotations

import torch

from torchrl_delight.gate import apply_gate, check_gate_arguments

DIAGNOSTIC_KEYS = ["gate_mean", "gate_kept_fraction", "delight_mean", "surprisal_mean", "entropy"]


class GateSettings:
    """Mixin for a TorchRL loss: ``eta``, ``gate`` and ``threshold`` as validated attributes.

    They are plain attributes, not buffers, so ``loss.eta = 0.5`` takes effect on
    the next forward without rebuilding the module or its optimizer.
    """

    def _init_gate(self, eta, gate, threshold) -> None:
        check_gate_arguments(eta=eta, gate=gate, threshold=threshold)
        self._eta, self._gate, self._threshold = float(eta), gate, float(threshold)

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

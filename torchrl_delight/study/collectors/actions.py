"""How the fast collector turns one policy call into actions: a softmax over discrete
actions, or a tanh-squashed Gaussian onto a continuous task's bounds.

Each sampler reads the policy's output for every slot and one block of its own
members' random draws per action (:class:`~torchrl_delight.study.collectors.episodes.MemberDraws`),
so a member's actions depend on its own stream only.
"""

from __future__ import annotations

import numpy as np
import torch

from torchrl_delight.study.envs.slots import slot_index


class CategoricalActions:
    """Integer actions drawn from ``softmax(logits)`` by inverse CDF, one uniform draw each."""

    draw_kind = "uniform"
    draws_per_action = 1

    def storage(self, steps: int, slots: int) -> np.ndarray:
        return np.zeros((steps, slots), dtype=np.int64)

    def __call__(self, logits: np.ndarray, live: np.ndarray, uniform: np.ndarray | None) -> np.ndarray:
        """Actions of the ``live`` slots (rows of ``logits`` flattened to ``[slots, actions]``); argmax if ``uniform`` is None."""
        n_actions = logits.shape[-1]
        logits = logits.reshape(-1, n_actions)
        rows = slot_index(live, len(logits))
        if uniform is None:
            return logits.argmax(-1)[rows]
        logits = logits[rows]
        if n_actions == 2:  # the CDF is the first action's probability alone: action 1 where it is below u
            # softmax(l)[0] = sigmoid(l0 - l1), through tanh, which cannot overflow
            first = 0.5 + 0.5 * np.tanh(0.5 * (logits[:, 0] - logits[:, 1]))
            return (first < uniform).astype(np.int64)
        weights = np.exp(logits - logits.max(-1, keepdims=True))
        cumulative = np.cumsum(weights, -1)
        # The first action whose cumulative probability exceeds u.
        index = (cumulative < (uniform * cumulative[:, -1])[:, None]).sum(-1)
        return np.minimum(index, n_actions - 1)


class TanhNormalActions:
    """Continuous actions ``mid + half * tanh(loc + scale * z)`` within ``[low, high]``, ``z ~ N(0, I)``.

    The same map as TorchRL's ``TanhNormal`` (``low``/``high`` bounds, its safe tanh
    keeping ``|tanh| <= 1 - eps``), so the loss scores exactly the action the
    environment was given. ``scale`` may broadcast (a state-independent ``[K, 1, d]``).
    """

    draw_kind = "normal"

    def __init__(self, low: list[float], high: list[float]):
        low, high = np.asarray(low, dtype=np.float32), np.asarray(high, dtype=np.float32)
        self.draws_per_action = len(low)
        self._mid = torch.from_numpy((high + low) / 2)
        self._half = torch.from_numpy((high - low) / 2)
        self._limit = 1.0 - torch.finfo(torch.float32).resolution

    def storage(self, steps: int, slots: int) -> np.ndarray:
        return np.zeros((steps, slots, self.draws_per_action), dtype=np.float32)

    def __call__(self, output: tuple[torch.Tensor, torch.Tensor], live: np.ndarray, normal: np.ndarray | None) -> np.ndarray:
        loc, scale = output
        d = self.draws_per_action
        loc = loc.reshape(-1, d)[torch.from_numpy(live)]
        if normal is not None:
            scale = scale.expand(*output[0].shape).reshape(-1, d)[torch.from_numpy(live)]
            loc = loc + scale * torch.from_numpy(normal.reshape(-1, d))
        return (self._mid + self._half * loc.tanh().clamp(-self._limit, self._limit)).numpy()


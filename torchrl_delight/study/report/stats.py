"""The report's statistics: bootstrap intervals over seeds, and who wins where they separate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from torchrl_delight.study.report.runs import Run
from torchrl_delight.study.runlog import trailing_mean

BOOTSTRAP_SAMPLES = 10_000


def bootstrap_ci(values, samples: int = BOOTSTRAP_SAMPLES, level: float = 0.95, seed: int = 0):
    """Mean and percentile-bootstrap CI of the mean; a single value is its own interval."""
    values = np.asarray(values, dtype=float)
    mean = float(values.mean())
    if len(values) < 2:
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    means = values[rng.integers(0, len(values), size=(samples, len(values)))].mean(axis=1)
    low, high = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return mean, float(low), float(high)


def curve_band(curves: list[np.ndarray], samples: int = 1000, seed: int = 0):
    """Per-episode mean and bootstrap CI over runs (curves truncated to the shortest)."""
    length = min(len(c) for c in curves)
    stack = np.stack([c[:length] for c in curves])  # runs x episodes
    mean = np.nanmean(stack, axis=0)
    if len(curves) < 2:
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    picks = rng.integers(0, len(curves), size=(samples, len(curves)))
    means = np.nanmean(stack[picks], axis=1)  # samples x episodes
    return mean, np.nanquantile(means, 0.025, axis=0), np.nanquantile(means, 0.975, axis=0)


# Trailing mean over up to ``window`` episodes, skipping NaNs (episodes without an update): the run log's.
rolling_mean = trailing_mean


@dataclass
class Cell:
    mean: float
    low: float
    high: float
    n: int

    def text(self) -> str:
        return f"{self.mean:.1f} ± {(self.high - self.low) / 2:.1f} [{self.low:.1f}, {self.high:.1f}] (n={self.n})"


def summarize(runs: list[Run], column: str) -> Cell:
    mean, low, high = bootstrap_ci([r.final[column] for r in runs])
    return Cell(mean, low, high, len(runs))


def separation(a: Cell, b: Cell) -> str:
    """The reports' rule: "a" where a's 95% interval lies wholly above b's, "b" where b's lies above a's, else
    "tie"; "one seed" where either side has a single run (its interval is a point: a separation would say nothing)."""
    if min(a.n, b.n) < 2:
        return "one seed"
    if a.low > b.high:
        return "a"
    if b.low > a.high:
        return "b"
    return "tie"


def winner(gated: Cell, vanilla: Cell, higher_is_better: bool, family: str) -> str:
    """The better side where the intervals separate (:func:`separation`), else "no separation" or "one seed"."""
    side = separation(gated, vanilla)
    if side == "tie":
        return "no separation"
    if side == "one seed":
        return side
    gated_name = "DPG" if family == "pg" else "D-DQN"
    above, below = (gated_name, "Vanilla") if side == "a" else ("Vanilla", gated_name)
    return above if higher_is_better else below

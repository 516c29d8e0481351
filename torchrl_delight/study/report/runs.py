"""Finished runs as the report reads them: one :class:`Run` per run directory."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from torchrl_delight.study.config import ACTOR_DEFAULTS
from torchrl_delight.study.runlog import METRICS_FILE, SUMMARY_FILE, read_metrics, read_summary

RECORD_KEYS = ("curve", "late", "curve_diagnostics", "final")

# Task -> (metrics column, label, higher is better). The study reports lengths where
# rewards are a constant per step, and rewards for LunarLander.
METRICS = {
    "cartpole": ("mean50_length", "Mean50 ep. length", True),
    "lunarlander": ("mean50_return", "Mean50 reward", True),
    "acrobot": ("mean50_length", "Mean50 ep. length", False),
    "mountaincar": ("mean50_length", "Mean50 ep. length", False),
}


DEFAULT_METRIC = ("mean50_return", "Mean50 return", True)


# Diagnostics are read over the same last 50 episodes as mean50, and smoothed over as
# many in the figures (one update per episode makes them noisy episode to episode).
LATE_EPISODES = 50


# A run of the study's own method; others are named by what they change (variant_of).
STUDY_VARIANT = "study"


@dataclass
class Run:
    path: Path
    env: str
    family: str
    gated: bool
    method: str
    shaping: str
    normalize: bool
    eta: float
    seed: int
    final: dict
    rows: list[dict]
    variant: str = STUDY_VARIANT  # what the run changes from the study's method: see variant_of
    epochs: int | None = None  # method.epochs: the PPO loop's passes over each rollout (None for other loops)
    root: Path | None = None  # the sweep (or run) directory it was found under
    gate: str = ""  # method.gate: the gate kind ("kondo": the Kondo gate)
    keep_fraction: float | None = None  # method.keep_fraction: the Kondo gate's kept share (None for other gates)
    price: float | None = None  # method.price: the Kondo gate's price (None for other gates)
    lag: int = 0  # actors.lag: the actor-learner loop's fixed lag of the actors' weights (0 for other loops)
    # The summary's compact record (runlog.compact_record): "curve", "late", "curve_diagnostics", "final";
    # empty for a summary written before it was recorded.
    record: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)  # the run's whole config, as its summary records it
    episodes: int | None = None  # episodes trained (the actor-learner loop's: learner updates)
    wall_seconds: float | None = None

    @property
    def tuned(self) -> bool:
        """Whether eta changes what the run computes (a gate, or the eta-matched entropy bonus)."""
        return self.gated or self.variant != STUDY_VARIANT

    @property
    def setting(self) -> tuple:
        """Runs that differ only in seed (and, for vanilla runs, in the unused eta)."""
        return (self.env, self.family, self.shaping, self.normalize)

    def curve(self, column: str) -> np.ndarray:
        return np.array([_float(r.get(column)) for r in self.rows])

    def late_mean(self, column: str, last: int = LATE_EPISODES) -> float:
        """``column`` averaged over the run's last ``last`` episodes (NaN if never logged)."""
        tail = self.curve(column)[-last:]
        return float(np.nanmean(tail)) if np.isfinite(tail).any() else math.nan


def variant_of(method: dict) -> str:
    """The study's method ("study"), or what a run changes from it, joined by "+":
    "relative" (the scale-free temperature), "shuffled" (surprisals permuted within the
    batch), "entropy_matched" (vanilla plus the gate's implied entropy bonus)."""
    changes = [
        name for name, option, default in (
            ("relative", "temperature", "absolute"),
            ("shuffled", "surprisal_pairing", "own"),
            ("entropy_matched", "entropy_bonus", "none"),
        )
        if method.get(option, default) != default
    ]
    return "+".join(changes) or STUDY_VARIANT


def _float(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _optional_float(value) -> float | None:
    return None if value is None else float(value)


def find_runs(roots: list[Path]) -> tuple[list[Run], list[str]]:
    """Complete runs under ``roots``, and a warning for each incomplete or unreadable one.

    A run is complete when its ``summary.json`` is: the tables need nothing else (a
    clean checkout holds only the committed summaries). Its ``metrics.csv``, where
    present, gives the curves and the late-training diagnostics; a run without one
    has no ``rows``, and the figures and diagnostics columns leave it out.
    """
    runs, warnings = [], []
    for root in roots:
        run_dirs = {path.parent for name in (METRICS_FILE, SUMMARY_FILE) for path in Path(root).rglob(name)}
        for run_dir in sorted(run_dirs):
            metrics_path = run_dir / METRICS_FILE
            summary = read_summary(run_dir)
            if summary is None:
                warnings.append(f"warning: skipping {run_dir}: incomplete (no complete summary.json)")
                continue
            try:
                cfg = summary["config"]
                runs.append(
                    Run(
                        path=run_dir,
                        env=cfg["env"]["name"],
                        family=cfg["method"]["family"],
                        gated=cfg["method"]["gate"] != "none",
                        method=cfg["method"]["name"],
                        shaping=cfg["env"].get("reward_shaping", "none"),
                        normalize=bool(cfg["method"].get("normalize_advantage", False)),
                        eta=float(summary["eta"]),
                        seed=int(summary["seed"]),
                        final={"mean50_return": summary["final_mean50_return"],
                               "mean50_length": summary["final_mean50_length"]},
                        rows=read_metrics(metrics_path) if metrics_path.exists() else [],
                        variant=variant_of(cfg["method"]),
                        epochs=int(cfg["method"]["epochs"]) if cfg["method"].get("epochs") is not None else None,
                        root=Path(root),
                        gate=str(cfg["method"].get("gate", "")),
                        keep_fraction=_optional_float(cfg["method"].get("keep_fraction")),
                        price=_optional_float(cfg["method"].get("price")),
                        lag=int((cfg.get("actors") or {}).get("lag") or 0),
                        record={key: summary[key] for key in RECORD_KEYS if isinstance(summary.get(key), dict)},
                        config=cfg,
                        episodes=int(summary["episodes"]) if summary.get("episodes") is not None else None,
                        wall_seconds=float(summary["wall_seconds"]) if summary.get("wall_seconds") is not None else None,
                    )
                )
            except (KeyError, TypeError, ValueError, OSError) as error:
                warnings.append(f"warning: skipping {run_dir}: unreadable ({type(error).__name__}: {error})")
    return _without_duplicates(runs, warnings), warnings


def _without_duplicates(runs: list[Run], warnings: list[str]) -> list[Run]:
    """One run per (setting, gate, eta, epochs, seed): the same seed twice would shrink the CIs falsely.

    A sweep holding the delight arms in PPO's loop (family ``ppo_pg``) is its own experiment: its PPO
    runs are not the continuous study's PPO runs of the same seed."""
    loop_roots = {run.root for run in runs if run.family == "ppo_pg"}
    seen: dict[tuple, Run] = {}
    for run in runs:
        key = (*run.setting, run.variant, run.gated, run.eta if run.tuned else None, run.epochs, run.seed,
               run.root in loop_roots, run.gate == "kondo", run.keep_fraction, run.price, run.lag,
               *_actor_learner_identity(run))
        if key in seen:
            warnings.append(f"warning: skipping {run.path}: same setting and seed as {seen[key].path}")
        else:
            seen[key] = run
    return list(seen.values())


def _actor_learner_identity(run: Run) -> tuple:
    """What else tells two actor-learner runs apart: their method (its actor term) and the task's and
    frictions' settings (``actors.*``, the reversal's H, M and reward shaping kappa); nothing for the other loops."""
    if run.family != "actor_learner":
        return ()
    actors, env = run.config.get("actors", {}), run.config.get("env", {})
    # An option at its default is left out: a summary written before the option existed holds no such key.
    set_options = ((k, v) for k, v in actors.items() if k != "ray_address" and not (k in ACTOR_DEFAULTS and v == ACTOR_DEFAULTS[k]))
    return (run.method, tuple(sorted((k, str(v)) for k, v in set_options)),
            env.get("length"), env.get("vocab"), env.get("kappa"), env.get("learner_updates"))


def metric_of(env: str):
    return METRICS.get(env, DEFAULT_METRIC)

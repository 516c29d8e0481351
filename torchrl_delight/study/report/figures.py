"""The report's figures (matplotlib, Agg backend): learning curves, eta sweeps, gate diagnostics."""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from torchrl_delight.study.report.runs import LATE_EPISODES, STUDY_VARIANT, Run, metric_of
from torchrl_delight.study.report.stats import bootstrap_ci, curve_band, rolling_mean
from torchrl_delight.study.report.tables import CONTROLS, RELATIVE, grid_order, row_label, sort_key, task_label

def save(fig, path: Path) -> Path:
    """Lay out, write (PNG, 110 dpi) and close ``fig``."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return path


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curves(runs: list[Run], out: Path) -> list[Path]:
    plt = pyplot()
    written = []
    by_env = defaultdict(list)
    for run in runs:
        if math.isclose(run.eta, 1.0) or not run.gated:
            if not run.normalize:
                by_env[run.env].append(run)
    for env, env_runs in sorted(by_env.items()):
        column, label, _ = metric_of(env)
        settings = sorted({r.setting for r in env_runs}, key=sort_key)
        fig, axes = plt.subplots(1, len(settings), figsize=(5.5 * len(settings), 4), squeeze=False)
        for ax, setting in zip(axes[0], settings):
            for gated, color in ((True, "tab:blue"), (False, "tab:orange")):
                group = [r for r in env_runs if r.setting == setting and r.gated == gated and (not gated or math.isclose(r.eta, 1.0))]
                if not group:
                    continue
                mean, low, high = curve_band([r.curve(column) for r in group])
                episodes = np.arange(1, len(mean) + 1)
                name = f"{group[0].method} (n={len(group)})"
                ax.plot(episodes, mean, color=color, label=name)
                ax.fill_between(episodes, low, high, color=color, alpha=0.25)
            ax.set_title(row_label(*setting[:3]))
            ax.set_xlabel("episode")
            ax.set_ylabel(label)
            ax.legend()
        written.append(save(fig, out / f"curves_{env}.png"))
    return written


ARM_STYLES = {  # (variant, normalize) -> colour, marker, line style
    (STUDY_VARIANT, False): ("tab:blue", "o", "-"),
    (STUDY_VARIANT, True): ("tab:green", "o", "-"),
    ("shuffled", False): ("tab:red", "s", "--"),
    ("entropy_matched", False): ("tab:purple", "^", "--"),
    (RELATIVE, False): ("tab:blue", "D", "-"),
    (RELATIVE, True): ("tab:green", "D", "-"),
}


ARM_NAMES = {STUDY_VARIANT: "DPG", **CONTROLS, RELATIVE: "DPG, relative eta"}


def _arm_series(grid: dict, env: str, shaping: str, variants: tuple[str, ...]):
    """(label, style, {eta: Cell}, {eta: [Run]}) of each arm of a task setting that ran."""
    for normalize in (False, True):
        entry = grid.get((env, shaping, normalize))
        if entry is None:
            continue
        for variant in variants:
            cells = entry["etas"] if variant == STUDY_VARIANT else entry["variants"].get(variant, {})
            runs = entry["runs"]["etas"] if variant == STUDY_VARIANT else entry["runs"]["variants"].get(variant, {})
            if len(cells) > 1:
                style = ARM_STYLES.get((variant, normalize), ("tab:gray", "x", ":"))
                yield f"{ARM_NAMES.get(variant, variant)}, {'standardised' if normalize else 'raw'} A", style, cells, runs


def _plot_against_eta(grid: dict, out: Path, variants: tuple[str, ...], name: str, xlabel: str) -> Path | None:
    """Final mean50 against eta, one panel per task setting, with each vanilla reference as a band."""
    panels = [key[:2] for key in grid_order(grid) if not key[2] and any(True for _ in _arm_series(grid, *key[:2], variants))]
    if not panels:
        return None
    plt = pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4.2), squeeze=False)
    for ax, (env, shaping) in zip(axes[0], panels):
        _, label, higher = metric_of(env)
        for label_, (color, marker, line), cells, _ in _arm_series(grid, env, shaping, variants):
            etas = np.array(list(cells))
            mean = np.array([c.mean for c in cells.values()])
            ax.errorbar(etas, mean, yerr=[mean - [c.low for c in cells.values()], [c.high for c in cells.values()] - mean],
                        color=color, marker=marker, linestyle=line, capsize=3, label=label_)
        for normalize, color in ((False, "tab:blue"), (True, "tab:green")):
            entry = grid.get((env, shaping, normalize))
            if entry is not None and entry["vanilla"] is not None:
                v = entry["vanilla"]
                ax.axhspan(v.low, v.high, color=color, alpha=0.12)
                ax.axhline(v.mean, color=color, linestyle=":", linewidth=1,
                           label=f"vanilla, {'standardised' if normalize else 'raw'} A")
        ax.set_xscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"final {label} ({'higher' if higher else 'lower'} is better)")
        ax.set_title(task_label(env, shaping))
        ax.legend(fontsize=7)
    return save(fig, out / name)


def plot_eta_sweep(grid: dict, out: Path) -> Path | None:
    return _plot_against_eta(grid, out, (STUDY_VARIANT, *CONTROLS), "eta_sweep.png", "eta")


def plot_relative(grid: dict, out: Path) -> Path | None:
    return _plot_against_eta(grid, out, (RELATIVE,), "relative_temperature.png", "relative eta (x the batch's median |chi|)")


SPREAD_COLUMNS = ("gate_mean", "gate_std", "gate_surprisal_corr", "entropy")


def plot_spread(grid: dict, out: Path) -> Path | None:
    """Each arm's late gate mean, spread, gate-surprisal correlation and entropy against eta
    (mean and 95% bootstrap CI over seeds of each run's last-50-episode mean)."""
    variants = (STUDY_VARIANT, *CONTROLS)
    panels = [key[:2] for key in grid_order(grid)
              if not key[2] and any(v in grid[key]["variants"] for v in CONTROLS)]
    if not panels:
        return None
    plt = pyplot()
    fig, axes = plt.subplots(len(SPREAD_COLUMNS), len(panels), figsize=(5.5 * len(panels), 3 * len(SPREAD_COLUMNS)), squeeze=False)
    for col, (env, shaping) in enumerate(panels):
        for label, (color, marker, line), _, runs in _arm_series(grid, env, shaping, variants):
            etas = sorted(runs)
            for row, column in enumerate(SPREAD_COLUMNS):
                values = [[r.late_mean(column) for r in runs[eta]] for eta in etas]
                points = [(eta, *bootstrap_ci(v)) for eta, v in zip(etas, values) if np.isfinite(v).all()]
                if not points:
                    continue
                x, mean, low, high = map(np.array, zip(*points))
                axes[row][col].errorbar(x, mean, yerr=[mean - low, high - mean], color=color, marker=marker,
                                        linestyle=line, capsize=2, label=label, markersize=4)
        for row, column in enumerate(SPREAD_COLUMNS):
            ax = axes[row][col]
            ax.set_xscale("log")
            ax.set_title(f"{task_label(env, shaping)}: {column}, last {LATE_EPISODES} episodes", fontsize=10)
            ax.set_xlabel("eta")
        axes[0][col].legend(fontsize=7)
    return save(fig, out / "gate_spread.png")


def plot_diagnostics(runs: list[Run], out: Path, by_eta: bool) -> Path | None:
    """gate_mean and entropy over training for gated runs: per task (eta = 1) or per eta."""
    plt = pyplot()
    gated = [r for r in runs if r.gated]
    if by_eta:
        groups = defaultdict(list)
        for r in gated:
            if r.family == "pg" and r.shaping == "none":
                groups[((r.env, r.normalize), r.eta)].append(r)
        if len({eta for _, eta in groups}) < 2:
            return None
        panels = sorted({panel for panel, _ in groups}, key=lambda p: sort_key((p[0], "pg", "none", p[1])))
    else:
        groups = defaultdict(list)
        for r in gated:
            if math.isclose(r.eta, 1.0) and not r.normalize:
                groups[(r.env, r.family, r.shaping)].append(r)
        if not groups:
            return None
        panels = sorted(groups, key=lambda k: sort_key((*k, False)))
    fig, axes = plt.subplots(2, len(panels), figsize=(5 * len(panels), 6.5), squeeze=False)
    cmap = plt.get_cmap("viridis")
    for col, panel in enumerate(panels):
        if by_eta:
            keys = sorted(k for k in groups if k[0] == panel)
            series = [(f"eta={key[1]:g}", groups[key], cmap(i / max(len(keys) - 1, 1))) for i, key in enumerate(keys)]
            title = f"{panel[0]}, {'standardised' if panel[1] else 'raw'} A"
        else:
            series = [("gated", groups[panel], "tab:blue")]
            title = row_label(*panel)
        for row, column in enumerate(("gate_mean", "entropy")):
            ax = axes[row][col]
            for name, group, color in series:
                mean, low, high = curve_band([rolling_mean(r.curve(column), LATE_EPISODES) for r in group])
                episodes = np.arange(1, len(mean) + 1)
                ax.plot(episodes, mean, color=color, label=name, linewidth=1)
                ax.fill_between(episodes, low, high, color=color, alpha=0.2)
            if column == "gate_mean":
                ax.axhline(0.5, color="gray", linestyle=":", linewidth=1)
            ax.set_title(f"{title}: {column} ({LATE_EPISODES}-episode mean)", fontsize=10)
            ax.set_xlabel("episode")
            if by_eta and row == 0:
                ax.legend(fontsize=7)
    return save(fig, out / ("gate_diagnostics_eta.png" if by_eta else "gate_diagnostics.png"))

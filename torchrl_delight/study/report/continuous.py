"""The continuous-control study: DPG, its vanilla twin and PPO on each task, against env steps."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from torchrl_delight.study.report.runs import STUDY_VARIANT, Run
from torchrl_delight.study.report.stats import Cell, curve_band, rolling_mean, summarize, winner

# Arm -> (label, colour), in the table's order. A run is an arm by its family and gate.
ARMS = {"dpg": ("DPG", "tab:blue"), "reinforce": ("REINFORCE", "tab:orange"), "ppo": ("PPO", "tab:green")}
CURVE_POINTS = 100
SURPRISAL_COLUMNS = ("surprisal_negative_fraction", "surprisal_clipped_fraction")


def arm_of(run: Run) -> str | None:
    if run.family == "ppo":
        return "ppo"
    if run.family == "pg" and run.variant == STUDY_VARIANT:
        return "dpg" if run.gated else "reinforce"
    return None


def continuous_arms(runs: list[Run]) -> dict:
    """task -> arm -> runs, for the tasks that have PPO runs (the continuous study's)."""
    tasks = {run.env for run in runs if run.family == "ppo"}
    arms = defaultdict(lambda: defaultdict(list))
    for run in runs:
        arm = arm_of(run)
        if run.env in tasks and arm is not None:
            arms[run.env][arm].append(run)
    return arms


def best_arm(cells: dict[str, Cell]) -> str:
    """The arm whose interval lies above every other's (higher return is better), else no separation."""
    for arm, cell in cells.items():
        if all(cell.low > other.high for name, other in cells.items() if name != arm):
            return ARMS[arm][0]
    return "no separation"


def _pairwise(a: Cell | None, b: Cell | None, names: tuple[str, str]) -> str:
    """Which of two arms wins where their intervals separate (higher return is better): the report's verdict."""
    if a is None or b is None:
        return "n/a"
    result = winner(a, b, True, "pg")
    return {"DPG": names[0], "Vanilla": names[1]}.get(result, result)


def continuous_markdown(arms: dict) -> str | None:
    if not arms:
        return None
    header = ["Task", *(f"{label} final mean50 return" for label, _ in ARMS.values()),
              "DPG vs REINFORCE", "DPG vs PPO", "Winner (95% CIs)", "env steps per run"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for task in sorted(arms):
        cells = {arm: summarize(runs, "mean50_return") for arm, runs in arms[task].items()}
        steps = sorted({run.rows[-1]["env_steps"] if run.rows else "?" for runs in arms[task].values() for run in runs})
        row = [task, *(cells[arm].text() if arm in cells else "n/a" for arm in ARMS),
               _pairwise(cells.get("dpg"), cells.get("reinforce"), ("DPG", "REINFORCE")),
               _pairwise(cells.get("dpg"), cells.get("ppo"), ("DPG", "PPO")),
               best_arm(cells), f"{min(map(int, steps)):,}-{max(map(int, steps)):,}" if steps != ["?"] else "?"]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def _on_step_grid(runs: list[Run], column: str, smooth: int | None = None):
    """Each run's ``column`` against its env steps, interpolated onto one grid up to the shortest run's steps."""
    steps = [np.array([float(r["env_steps"]) for r in run.rows]) for run in runs]
    end = min(s[-1] for s in steps)
    grid = np.linspace(0, end, CURVE_POINTS)
    curves = []
    for run, s in zip(runs, steps):
        values = run.curve(column)
        if smooth:
            values = rolling_mean(values, smooth)
        finite = np.isfinite(values)
        curves.append(np.interp(grid, s[finite], values[finite]) if finite.any() else np.full_like(grid, np.nan))
    return grid, curves


def _plot_by_task(arms: dict, out: Path, name: str, columns: tuple[str, ...], arm_names: tuple[str, ...], smooth=None) -> Path | None:
    from torchrl_delight.study.report.figures import pyplot, save

    if not arms:
        return None
    plt = pyplot()
    tasks = sorted(arms)
    fig, axes = plt.subplots(len(columns), len(tasks), figsize=(5 * len(tasks), 3.6 * len(columns)), squeeze=False)
    for col, task in enumerate(tasks):
        for row, column in enumerate(columns):
            ax = axes[row][col]
            for arm in arm_names:
                runs = arms[task].get(arm)
                if not runs:
                    continue
                label, color = ARMS[arm]
                grid, curves = _on_step_grid(runs, column, smooth)
                if not np.isfinite(curves).any():  # not logged by this arm
                    continue
                mean, low, high = curve_band(curves)
                ax.plot(grid, mean, color=color, label=f"{label} (n={len(runs)})", linewidth=1.2)
                ax.fill_between(grid, low, high, color=color, alpha=0.2)
            ax.set_title(f"{task}: {column}", fontsize=10)
            ax.set_xlabel("env steps")
            ax.legend(fontsize=7)
    return save(fig, out / name)


def plot_continuous(arms: dict, out: Path) -> list[Path]:
    """Learning curves (mean50 return against env steps) of every arm, and the PG arms'
    surprisal diagnostics (shares of negative and of clipped surprisals, 50-episode means)."""
    paths = [
        _plot_by_task(arms, out, "continuous_curves.png", ("mean50_return",), tuple(ARMS)),
        _plot_by_task(arms, out, "continuous_surprisal.png", SURPRISAL_COLUMNS, ("dpg", "reinforce"), smooth=50),
    ]
    return [path for path in paths if path is not None]

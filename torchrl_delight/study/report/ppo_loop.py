"""The delight gate in PPO's loop (``+experiment=ppo_loop``): PPO, DG at two etas and the vanilla
twin, at PPO's epochs and at one epoch a rollout, on each task; from the runs' summaries alone.

A run is one of the PPO loop's arms by its method (``ppo``; ``ppo_dg``, ``ppo_pg``: family
``ppo_pg``), its eta (DG's only) and its ``method.epochs``. Only sweeps that hold the delight arms
(a run of family ``ppo_pg``) are read: the continuous study's PPO runs, which share PPO's method,
stay out of these tables. The curves and diagnostics come from each summary's compact record
(``runlog.compact_record``), or from the run's ``metrics.csv`` where an older summary has none.
"""

from __future__ import annotations

import math
import warnings
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torchrl_delight.study.report.runs import Run
from torchrl_delight.study.report.stats import Cell, curve_band, separation, summarize
from torchrl_delight.study.runlog import compact_record

METHODS = ("ppo", "ppo_dg", "ppo_pg")
LOOP_FAMILY = "ppo_pg"  # the delight arms' family: a sweep holding one is a PPO-loop sweep
PPO_EPOCHS = "ppo"  # an arm at its task's PPO epochs (10 on the continuous tasks, 4 on the discrete ones)
# Late diagnostics (last 50 episodes, mean over seeds) in the second table, in its order.
DIAGNOSTICS = ("gate_mean", "gate_std", "gate_kept_fraction", "entropy", "surprisal_negative_fraction",
               "surprisal_clipped_fraction", "staleness_mean", "staleness_max")
CURVE_GRID = 100
TASKS_PER_ROW = 5


@dataclass(frozen=True)
class Arm:
    method: str
    eta: float | None  # DG's; None for PPO and the vanilla twin (eta changes nothing they compute)
    epochs: object  # PPO_EPOCHS, or a number of epochs other than the task's PPO epochs

    @property
    def label(self) -> str:
        name = {"ppo": "PPO", "ppo_pg": "vanilla"}.get(self.method) or f"DG η={self.eta:g}"
        return name if self.epochs == PPO_EPOCHS else f"{name}, {self.epochs} epoch{'s' if self.epochs != 1 else ''}"

    def sort_key(self):
        return (self.epochs != PPO_EPOCHS, 0 if self.epochs == PPO_EPOCHS else -self.epochs,
                METHODS.index(self.method) if self.method != "ppo_pg" else 3, -(self.eta or 0))

    def style(self) -> tuple[str, str]:
        """(colour, line style): one colour per method and eta, dashed away from PPO's epochs."""
        if self.method == "ppo":
            color = "tab:green"
        elif self.method == "ppo_pg":
            color = "tab:orange"
        else:
            color = "tab:blue" if math.isclose(self.eta, 1.0) else "tab:purple" if math.isclose(self.eta, 0.01) else "tab:red"
        return color, "-" if self.epochs == PPO_EPOCHS else "--"


def loop_roots(runs: list[Run]) -> set:
    """The sweep directories that hold the delight arms in PPO's loop."""
    return {run.root for run in runs if run.family == LOOP_FAMILY}


def ppo_loop_arms(runs: list[Run]) -> dict:
    """task -> Arm -> runs, for the PPO-loop sweeps' runs (empty where there are none)."""
    roots = loop_roots(runs)
    chosen = [run for run in runs if run.root in roots and run.method in METHODS]
    tasks = {run.env for run in chosen if run.family == LOOP_FAMILY}
    by_task = defaultdict(list)
    for run in chosen:
        if run.env in tasks:
            by_task[run.env].append(run)
    arms = {}
    for task, task_runs in sorted(by_task.items()):
        ppo = Counter(run.epochs for run in task_runs if run.method == "ppo")
        # The task's PPO epochs: its PPO runs' (their most common), else its most epochs where more
        # than one (no task's PPO trains one epoch a rollout: a task whose one-epoch arms alone have
        # finished keeps them labelled as such).
        ppo_epochs = ppo.most_common(1)[0][0] if ppo else max(run.epochs or 0 for run in task_runs)
        if not ppo and ppo_epochs == 1:
            ppo_epochs = None
        groups = defaultdict(list)
        for run in task_runs:
            epochs = PPO_EPOCHS if run.epochs == ppo_epochs else run.epochs
            groups[Arm(run.method, run.eta if run.gated else None, epochs)].append(run)
        arms[task] = dict(sorted(groups.items(), key=lambda item: item[0].sort_key()))
    return arms


def _arms_in_order(arms: dict) -> list[Arm]:
    return sorted({arm for task_arms in arms.values() for arm in task_arms}, key=Arm.sort_key)


def comparisons(arms: dict) -> list[tuple[Arm, Arm]]:
    """(DG arm, reference arm) pairs: each DG eta against PPO (at PPO's epochs), and each DG arm
    against the vanilla twin at its epochs."""
    order = _arms_in_order(arms)
    pairs = []
    for arm in order:
        if arm.method == "ppo_dg" and arm.epochs == PPO_EPOCHS:
            pairs.append((arm, Arm("ppo", None, PPO_EPOCHS)))
    for arm in order:
        if arm.method == "ppo_dg":
            pairs.append((arm, Arm("ppo_pg", None, arm.epochs)))
    return pairs


def verdict(dg: Cell | None, other: Cell | None) -> str:
    """"DG" or "other" where the 95% intervals separate (higher return is better), else "tie"; "one seed"
    where either arm has a single run (:func:`stats.separation`, the reports' rule); "n/a" where either has none."""
    if dg is None or other is None:
        return "n/a"
    side = separation(dg, other)
    return {"a": "DG", "b": "other"}.get(side, side)


def _cells(arms: dict) -> dict:
    return {task: {arm: summarize(runs, "mean50_return") for arm, runs in task_arms.items()} for task, task_arms in arms.items()}


def _steps(runs: list[Run]) -> str:
    ends = [record_of(run).get("curve", {}).get("env_steps", [None])[-1] for run in runs]
    ends = sorted(int(end) for end in ends if end is not None)
    if not ends:
        return "?"
    return f"{ends[0]:,}" if ends[0] == ends[-1] else f"{ends[0]:,}-{ends[-1]:,}"


def _number(value: float) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.3g}"


def ppo_loop_markdown(arms: dict) -> str | None:
    """``ppo_loop.md``: final mean50 returns per task and arm, the verdicts with their margins, a
    count of the verdicts over tasks, and the late gate and staleness diagnostics."""
    if not arms:
        return None
    order = _arms_in_order(arms)
    cells = _cells(arms)
    pairs = comparisons(arms)
    lines = [
        "# The gate in PPO's loop", "",
        "Final mean50 return (the last 50 episodes' mean return) per arm: mean ± half-width "
        "[95% bootstrap CI over seeds] (n seeds). Arms without an epoch count run at the task's PPO "
        "epochs (`method.epochs`).", "",
    ]
    header = ["Task", "env steps", *(arm.label for arm in order)]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for task, task_arms in arms.items():
        runs = [run for group in task_arms.values() for run in group]
        row = [task, _steps(runs), *(cells[task][arm].text() if arm in cells[task] else "n/a" for arm in order)]
        lines.append("| " + " | ".join(row) + " |")
    if pairs:
        lines += ["", "Verdicts: the winner where the two 95% intervals separate, else tie; "
                  "Δ = DG's mean minus the other arm's.", ""]
        header = ["Task"]
        for dg, other in pairs:
            header += [f"{dg.label} vs {other.label}", "Δ"]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        counts = {pair: Counter() for pair in pairs}
        for task in arms:
            row = [task]
            for dg, other in pairs:
                a, b = cells[task].get(dg), cells[task].get(other)
                result = verdict(a, b)
                counts[(dg, other)][result] += 1
                row += [{"DG": "DG", "other": other.label}.get(result, result),
                        f"{a.mean - b.mean:+.1f}" if a is not None and b is not None else "n/a"]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
        for dg, other in pairs:
            count = counts[(dg, other)]
            compared = count["DG"] + count["tie"] + count["other"]
            missing = "".join(f" ({count[key]} {why})" for key, why in (("n/a", "without both arms"),
                                                                         ("one seed", "with one seed of an arm")) if count[key])
            lines.append(f"- **{dg.label} vs {other.label}**: DG beats {other.label} on {count['DG']} of "
                         f"{compared} tasks, ties on {count['tie']}, loses on {count['other']}{missing}.")
    lines += ["", "Late diagnostics: each over the run's last 50 episodes, averaged over its seeds "
              "(– where the arm does not log it).", ""]
    header = ["Task", "Arm", *DIAGNOSTICS]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for task, task_arms in arms.items():
        for arm, runs in task_arms.items():
            row = [task, arm.label, *(_number(late_mean(runs, column)) for column in DIAGNOSTICS)]
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def record_of(run: Run) -> dict:
    """The run's compact record: its summary's, else computed from its metrics.csv (older summaries)."""
    if run.record:
        return run.record
    if run.rows:
        run.record = compact_record(run.rows)
    return run.record


def late_mean(runs: list[Run], column: str) -> float:
    """``column``'s late value (last 50 episodes) averaged over the runs that logged it."""
    values = [record_of(run).get("late", {}).get(column) for run in runs]
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else math.nan


def _series(run: Run, column: str):
    """(env steps, values) of ``column`` at the run's curve points, or None if not recorded."""
    record = record_of(run)
    part = record.get("curve" if column == "mean50_return" else "curve_diagnostics", {})
    if column not in part or "env_steps" not in record.get("curve", {}):
        return None
    steps = np.asarray(record["curve"]["env_steps"], dtype=float)  # the diagnostics share the curve's points
    values = np.array([math.nan if v is None else v for v in part[column]], dtype=float)
    return steps, values


def on_grid(runs: list[Run], column: str):
    """Every run's ``column`` interpolated onto one grid up to the shortest run's last point, or None."""
    series = [s for s in (_series(run, column) for run in runs) if s is not None]
    if not series:
        return None, []
    grid = np.linspace(0, min(steps[-1] for steps, _ in series), CURVE_GRID)
    curves = []
    for steps, values in series:
        finite = np.isfinite(values)
        if not finite.any():
            continue
        curve = np.interp(grid, steps[finite], values[finite])
        curve[grid < steps[finite][0]] = math.nan  # before the run's first episode ended
        curves.append(curve)
    return grid, curves


def _plot(arms: dict, out: Path, name: str, columns: tuple[str, ...]) -> Path | None:
    from torchrl_delight.study.report.figures import pyplot, save

    plotted = [(task, task_arms) for task, task_arms in arms.items()
               if any(on_grid(runs, column)[1] for runs in task_arms.values() for column in columns)]
    if not plotted:
        return None
    plt = pyplot()
    per_row = min(TASKS_PER_ROW, len(plotted))
    task_rows = math.ceil(len(plotted) / per_row)
    fig, axes = plt.subplots(task_rows * len(columns), per_row, figsize=(4.6 * per_row, 3.3 * task_rows * len(columns)),
                             squeeze=False)
    for ax in axes.flat:
        ax.set_visible(False)
    for i, (task, task_arms) in enumerate(plotted):
        for j, column in enumerate(columns):
            ax = axes[(i // per_row) * len(columns) + j][i % per_row]
            ax.set_visible(True)
            for arm, runs in task_arms.items():
                grid, curves = on_grid(runs, column)
                if not curves:
                    continue
                color, line = arm.style()
                with warnings.catch_warnings():  # NaN before the first episode ends
                    warnings.simplefilter("ignore", RuntimeWarning)
                    mean, low, high = curve_band(curves)
                ax.plot(grid, mean, color=color, linestyle=line, linewidth=1.2, label=f"{arm.label} (n={len(curves)})")
                ax.fill_between(grid, low, high, color=color, alpha=0.15)
            ax.set_title(f"{task}: {column}", fontsize=9)
            ax.set_xlabel("env steps", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.legend(fontsize=6)
    return save(fig, out / name)


def plot_ppo_loop(arms: dict, out: Path) -> list[Path]:
    """``ppo_loop_curves.png`` (mean50 return against env steps, a line and 95% band per arm) and
    ``ppo_loop_staleness.png`` (staleness_mean and gate_mean, 50-episode means, over training)."""
    paths = [_plot(arms, out, "ppo_loop_curves.png", ("mean50_return",)),
             _plot(arms, out, "ppo_loop_staleness.png", ("staleness_mean", "gate_mean"))]
    return [path for path in paths if path is not None]

"""Stale, buggy and noisy actors (``+experiment=frictions``): the actor-learner loop's learner methods
under each friction, per task; from the runs' summaries alone.

A run is of the actor-learner loop by its family (``actor_learner``). Its task is its environment (token
reversal's with its H and M), its setting the frictions its config sets (``actors.*``): none, one
friction at a strength (a point on that friction's axis, where the no-friction setting is strength 0),
or several together. The metric is the task's: the greedy policy's final error on digits and token
reversal (the summary's ``final.greedy_error``, lower is better), the final mean50 return on the
control tasks (higher is better).
"""

from __future__ import annotations

import math
import textwrap
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torchrl_delight.study.report.runs import Run
from torchrl_delight.study.report.stats import Cell, bootstrap_ci, separation
from torchrl_delight.study.runlog import INJECTED_FLAGS, INJECTED_STATS

FAMILY = "actor_learner"
ERROR_TASKS = ("digits", "reverse")  # their metric is the greedy error; the others' the final mean50 return
# The frictions, each an axis of strengths: (label, the actors.* option, the lag mode it needs or None).
AXES = (("lag, fixed", "lag", "fixed"), ("lag, uniform", "lag", "uniform"), ("buggy", "buggy", None),
        ("landmines", "landmines", None), ("reward noise", "reward_noise", None), ("discovery", "discovery", None), ("bits", "bits", None))
# Methods in the tables' order, with their labels and colours.
METHODS = {
    ("async_dg", 1.0): ("DG η=1", "tab:blue"), ("async_dg", 0.01): ("DG η=0.01", "tab:purple"),
    ("async_pg", None): ("PG (ungated)", "tab:orange"), ("async_is", None): ("IS capped", "tab:green"),
    ("async_is_uncapped", None): ("IS uncapped", "tab:olive"), ("async_ppo", None): ("PPO-clip", "tab:red"),
    ("async_vtrace", None): ("V-trace", "tab:brown"), ("async_supervised", None): ("supervised", "tab:gray"),
}
DG_METHODS = (("async_dg", 1.0), ("async_dg", 0.01))
# DG's references in the verdicts: exact importance weighting first (the paper's headline), then the rest.
REFERENCES = (("async_is", None), ("async_is_uncapped", None), ("async_ppo", None), ("async_vtrace", None), ("async_pg", None))
DIAGNOSTICS = ("version_lag_mean", "version_lag_max", "staleness_mean", "staleness_max", "importance_ratio_max", "gate_mean")
NONE = "none"
TOGETHER = "together"
# What the learner leaves the broken answers out of, by actors.exclude_broken: a setting's label.
EXCLUDED = {"baseline": "baseline", "loss": "loss", "both": "baseline and the loss"}


@dataclass(frozen=True, order=True)
class Setting:
    """What a run's actors do: ``axis`` NONE, an AXES label, or TOGETHER (``strength`` then names them);
    ``recorded``, the probability a token the injected answers are recorded with (``actors.injected_prob``,
    egg's convention), or None where the actor records its policy's own; ``excluded``, what the learner leaves
    the broken answers out of (``actors.exclude_broken``, a diagnostic), or None. Neither is a friction: each
    sets a run apart."""

    axis: str
    strength: object
    recorded: float | None = None
    excluded: str | None = None

    @property
    def label(self) -> str:
        if self.axis == NONE:
            return "no friction"
        base = f"together: {self.strength}" if self.axis == TOGETHER else f"{self.axis} {self.strength:g}"
        return base + self.suffix

    @property
    def suffix(self) -> str:
        """What sets the run apart other than its frictions: how the injected answers are recorded, what the learner
        leaves the broken ones out of."""
        recorded = "" if self.recorded is None else f", injected prob {self.recorded:g}"
        return recorded + ("" if self.excluded is None else f", broken out of the {EXCLUDED[self.excluded]}")

    def sort_key(self):
        order = [NONE, *(label for label, _, _ in AXES), TOGETHER]
        strength = self.strength if isinstance(self.strength, (int, float)) else str(self.strength)
        return (order.index(self.axis), self.recorded is not None, self.excluded or "", strength)


@dataclass(frozen=True, order=True)
class Task:
    """What a run learns: its environment, for token reversal with the answer's length H, its vocabulary M
    and the reward's shaping kappa (a shaped reward pays for partly right answers: another task)."""

    env: str
    length: int | None = None
    vocab: int | None = None
    kappa: float = 0.0

    def __str__(self) -> str:
        if self.env != "reverse":
            return self.env
        return f"reverse {self.size}" + (f" kappa={self.kappa:g}" if self.kappa else "")

    @property
    def size(self) -> str:
        return f"H={self.length} M={self.vocab}"

    @property
    def bits(self) -> float:
        """The answer's bits ``H log2 M``: a token-reversal task's difficulty."""
        return self.length * math.log2(self.vocab)

    @property
    def error_metric(self) -> bool:
        return self.env in ERROR_TASKS


def task_of(run: Run) -> Task:
    env = run.config.get("env", {})
    if run.env == "reverse":
        return Task("reverse", int(env.get("length")), int(env.get("vocab")), float(env.get("kappa") or 0.0))
    return Task(run.env)


def setting_of(run: Run) -> Setting:
    actors = run.config.get("actors", {})
    active = []
    for label, option, mode in AXES:
        value = actors.get(option)
        if value in (None, 0, 0.0) or (mode is not None and actors.get("lag_mode", "fixed") != mode):
            continue
        active.append((label, float(value)))
    recorded = None if actors.get("injected_prob") is None else float(actors["injected_prob"])
    excluded = None if actors.get("exclude_broken", "none") == "none" else str(actors["exclude_broken"])
    if not active:
        return Setting(NONE, 0.0)
    if len(active) == 1:
        return Setting(*active[0], recorded, excluded)
    return Setting(TOGETHER, ", ".join(f"{label} {value:g}" for label, value in active), recorded, excluded)


def method_of(run: Run) -> tuple:
    return (run.method, float(run.eta) if run.method == "async_dg" else None)


def label_of(method: tuple) -> str:
    label = METHODS.get(method, (None,))[0]
    if label is None:
        return method[0] if method[1] is None else f"{method[0]} η={method[1]:g}"
    return label


def metric_value(run: Run) -> float:
    """The run's final metric: its greedy error (digits, reversal) or its final mean50 return."""
    if task_of(run).error_metric:
        value = run.record.get("final", {}).get("greedy_error")
        return math.nan if value is None else float(value)
    return float(run.final["mean50_return"])


def frictions_grid(runs: list[Run]) -> dict:
    """task -> Setting -> method -> runs, for the actor-learner loop's runs (empty where there are none)."""
    grid = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for run in runs:
        if run.family == FAMILY and math.isfinite(metric_value(run)):
            grid[task_of(run)][setting_of(run)][method_of(run)].append(run)
    return {task: {setting: dict(by_method) for setting, by_method in sorted(settings.items(), key=lambda i: i[0].sort_key())}
            for task, settings in sorted(grid.items())}


def _methods(settings: dict) -> list[tuple]:
    present = {method for by_method in settings.values() for method in by_method}
    known = [m for m in METHODS if m in present]
    return known + sorted(present - set(known), key=str)


def cell(runs: list[Run]) -> Cell:
    mean, low, high = bootstrap_ci([metric_value(run) for run in runs])
    return Cell(mean, low, high, len(runs))


def _text(c: Cell, error: bool) -> str:
    if error:
        return f"{100 * c.mean:.1f}% ± {50 * (c.high - c.low):.1f} [{100 * c.low:.1f}, {100 * c.high:.1f}] (n={c.n})"
    return c.text()


def verdict(a: Cell | None, b: Cell | None, lower_is_better: bool) -> str:
    """"a" or "b" where the 95% intervals separate (the better side by the metric), else "tie"; "one seed"
    where either has a single run (:func:`stats.separation`, the reports' rule); "n/a" where either has no runs."""
    if a is None or b is None:
        return "n/a"
    side = separation(a, b)  # which is above
    if side in ("a", "b") and lower_is_better:
        return "b" if side == "a" else "a"
    return side


def best(cells: dict, lower_is_better: bool) -> str:
    """The RL method with the best mean, and those whose intervals do not separate from it (the floor left out)."""
    rl = {m: c for m, c in cells.items() if m[0] != "async_supervised"}
    if not rl:
        return "n/a"
    top = (min if lower_is_better else max)(rl, key=lambda m: rl[m].mean)
    tied = [m for m in rl if m != top and verdict(rl[top], rl[m], lower_is_better) in ("tie", "one seed")]
    return label_of(top) + (f" (tied: {', '.join(label_of(m) for m in tied)})" if tied else "")


def _mean(values) -> float:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.mean(values)) if values else math.nan


def _number(value: float) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{value:.3g}"


def updates_per_second(runs: list[Run]) -> float:
    return _mean([run.episodes / run.wall_seconds for run in runs if run.episodes and run.wall_seconds])


def _budget(runs: list[Run]) -> str:
    ends = sorted({run.episodes for run in runs if run.episodes})
    return "?" if not ends else f"{ends[0]:,}" if len(ends) == 1 else f"{ends[0]:,}-{ends[-1]:,}"


def frictions_markdown(grid: dict) -> str | None:
    """``frictions.md``: per task, the final metric per setting and method (mean ± half-width [95%
    bootstrap CI over seeds] (n)); DG's verdicts against each reference with the margins; the late
    version-lag and staleness diagnostics; learner updates a second per method."""
    if not grid:
        return None
    lines = ["# Stale, buggy and noisy actors", "",
             "Final metric per method and setting: mean ± half-width [95% bootstrap CI over seeds] (n seeds); the "
             "greedy error on held-out inputs for digits and token reversal (lower is better), the final mean50 return "
             "on the control tasks (higher is better). Verdicts: the winner where the two 95% intervals separate, else "
             "tie (one seed: either side has a single run, so no interval); Δ = DG's mean minus the other's (error in percentage points). Best: the RL method with the best mean "
             "and those whose intervals overlap its (the supervised floor left out)."]
    for task, settings in grid.items():
        error = task.error_metric
        methods = _methods(settings)
        runs = [run for by_method in settings.values() for group in by_method.values() for run in group]
        cells = {s: {m: cell(r) for m, r in by_method.items()} for s, by_method in settings.items()}
        lines += ["", f"## {task}", "", f"Learner updates a run: {_budget(runs)}. Metric: "
                  f"{'greedy error' if error else 'final mean50 return'}.", ""]
        header = ["Setting", *(label_of(m) for m in methods), "Best"]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for setting, by_cell in cells.items():
            row = [setting.label, *(_text(by_cell[m], error) if m in by_cell else "n/a" for m in methods), best(by_cell, error)]
            lines.append("| " + " | ".join(row) + " |")
        for dg in (dg for dg in DG_METHODS if dg in methods):  # a verdict table per DG arm
            refs = [ref for ref in REFERENCES if ref in methods]
            if not refs:
                continue
            header = ["Setting"]
            for ref in refs:
                header += [f"{label_of(dg)} vs {label_of(ref)}", "Δ"]
            lines += ["", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            for setting, by_cell in cells.items():
                row = [setting.label]
                for ref in refs:
                    a, b = by_cell.get(dg), by_cell.get(ref)
                    result = verdict(a, b, error)
                    row += [{"a": "DG", "b": label_of(ref)}.get(result, result),
                            "n/a" if a is None or b is None else f"{(100 if error else 1) * (a.mean - b.mean):+.1f}"]
                lines.append("| " + " | ".join(row) + " |")
        lines += ["", "Diagnostics, each over the run's last 50 learner updates, averaged over its seeds (– where a method "
                  "does not log it), and learner updates a second (the run's updates over its wall time).", ""]
        header = ["Setting", "Method", *DIAGNOSTICS, "updates/s"]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for setting, by_method in settings.items():
            for method in methods:
                if method not in by_method:
                    continue
                group = by_method[method]
                late = [_number(_mean([run.record.get("late", {}).get(column) for run in group])) for column in DIAGNOSTICS]
                lines.append("| " + " | ".join([setting.label, label_of(method), *late, f"{updates_per_second(group):.0f}"]) + " |")
        lines += injected_markdown(settings, methods)
        lines += ["", "Learner updates a second per method, over all its runs on the task:", "",
                  "| Method | updates/s | runs |", "|---|---|---|"]
        for method in methods:
            group = [run for by_method in settings.values() for run in by_method.get(method, [])]
            lines.append(f"| {label_of(method)} | {updates_per_second(group):.0f} | {len(group)} |")
    lines += sizes_markdown(sizes_grid(grid))
    return "\n".join(lines) + "\n"


def injected_markdown(settings: dict, methods: list) -> list[str]:
    """Per setting, method and kind of injected term its runs logged (INJECTED_FLAGS): the terms' mean advantage,
    gate weight and pushes, early (at the summary's first curve point, the run's first 1%: the trailing mean of 50
    updates, updates 51-100 of 10,000) and late (its last 50 updates), over seeds; nothing where no run logged them."""
    def value(run: Run, column: str, early: bool):
        if early:
            return (run.record.get("curve_diagnostics", {}).get(column) or [None])[0]
        return run.record.get("late", {}).get(column)

    rows = []
    for setting, by_method in settings.items():
        for method in methods:
            group = by_method.get(method, [])
            for flag in INJECTED_FLAGS:
                if not any(f"advantage_mean_{flag}" in run.record.get("late", {}) for run in group):
                    continue
                numbers = [_number(_mean([value(run, f"{stat}_mean_{flag}", early) for run in group]))
                           for stat in INJECTED_STATS for early in (True, False)]
                rows.append("| " + " | ".join([setting.label, label_of(method), flag, *numbers]) + " |")
    if not rows:
        return []
    header = ["Setting", "Method", "terms", *(f"{stat.replace('_', ' ')} {when}" for stat in INJECTED_STATS
                                              for when in ("early", "late"))]
    return ["", "The injected terms alone (broken: a broken actor's or a landmine's; discovered: the discovered answers): "
            "their mean advantage A, gate weight w and push towards the injected answer, max(w A, 0), and away from it, "
            "max(-w A, 0) (the ungated twin's w is 1), over the 50 updates up to the run's first 1% (early: updates 51-100 "
            "of 10,000) and its last 50 (late), averaged over its seeds (– where a method has no gate):", "",
            "| " + " | ".join(header) + " |", "|" + "---|" * len(header), *rows]


def sizes_grid(grid: dict) -> dict:
    """(kappa, Setting) -> reversal Task -> method -> runs, for the token-reversal settings trained at more
    than one (H, M) on one reward, the tasks in order of difficulty (the answer's bits, then H): does a gap
    between methods grow with the task?"""
    by_setting = defaultdict(dict)
    for task, settings in grid.items():
        if task.env == "reverse":
            for setting, by_method in settings.items():
                by_setting[(task.kappa, setting)][task] = by_method
    return {key: dict(sorted(tasks.items(), key=lambda item: (item[0].bits, item[0].length)))
            for key, tasks in sorted(by_setting.items(), key=lambda item: (item[0][0], item[0][1].sort_key())) if len(tasks) > 1}


def _sizes_title(key: tuple) -> str:
    kappa, setting = key
    return (f"shaped reward kappa={kappa:g}" if kappa else "exact-match reward") + f": {setting.label}"


def sizes_markdown(sizes: dict) -> list[str]:
    """The token-reversal settings trained at several (H, M): a row per method, a column per task."""
    lines = []
    for key, tasks in sizes.items():
        methods = _methods(tasks)
        lines += ["", f"## Token reversal by (H, M): {_sizes_title(key)}", "",
                  "Greedy error per method (rows) and task (columns, by the answer's bits H log2 M); n/a where a "
                  "method did not run.", ""]
        header = ["Method", *(task.size for task in tasks)]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for method in methods:
            row = [label_of(method), *(_text(cell(by_method[method]), True) if method in by_method else "n/a"
                                       for by_method in tasks.values())]
            lines.append("| " + " | ".join(row) + " |")
    return lines


def _panels(settings: dict) -> list[tuple[str, str, list[Setting]]]:
    """(axis, title, settings): each friction axis with runs, with the no-friction setting as its strength 0,
    a panel for each way the injected answers are recorded (two on one axis would share its strengths); the
    settings of several frictions together on a panel of their own. A diagnostic with the broken answers excluded
    is no friction's strength: it is left to the tables."""
    panels = []
    settings = [s for s in settings if s.excluded is None]
    none = [s for s in settings if s.axis == NONE]
    for label, _, _ in AXES:
        on_axis = sorted((s for s in settings if s.axis == label), key=Setting.sort_key)
        for suffix in dict.fromkeys(s.suffix for s in on_axis):
            panels.append((label, label + suffix, none + [s for s in on_axis if s.suffix == suffix]))
    together = [s for s in settings if s.axis == TOGETHER]
    if together:
        panels.append((TOGETHER, TOGETHER, none + together))
    return panels or [(NONE, NONE, none)]


def _draw_method(ax, method: tuple, points: list[tuple[float, Cell]], scale: float) -> None:
    """One method's line of means and its 95% band on ``ax``; the supervised floor dashed, as a floor."""
    if not points:
        return
    label, color = METHODS.get(method, (label_of(method), None))
    xs = [x for x, _ in points]
    ax.plot(xs, [scale * c.mean for _, c in points], marker="o", markersize=3, linewidth=1.2, color=color, label=label,
            linestyle="--" if method[0] == "async_supervised" else "-")
    ax.fill_between(xs, [scale * c.low for _, c in points], [scale * c.high for _, c in points], color=color, alpha=0.12)


def _legend_of_every_method(axes) -> None:
    """One legend, on the first panel, naming each method drawn on any panel (a method may miss the first)."""
    labelled = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            labelled.setdefault(label, handle)
    axes[0].legend(list(labelled.values()), list(labelled), fontsize=6)


def plot_frictions(grid: dict, out: Path) -> list[Path]:
    """``frictions_<task>.png``: the metric against each friction's strength, a line per method with its
    95% interval (the paper's figure); frictions together on a panel of their own, by setting."""
    from torchrl_delight.study.report.figures import pyplot, save

    paths = []
    for task, settings in grid.items():
        panels = _panels(settings)
        plt = pyplot()
        fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.4), squeeze=False, sharey=True)
        error = task.error_metric
        for ax, (axis, title, on_axis) in zip(axes[0], panels):
            positions = list(range(len(on_axis))) if axis in (TOGETHER, NONE) else [float(s.strength) for s in on_axis]
            if axis.startswith("lag"):
                ax.set_xscale("symlog", linthresh=10)
            if error:  # errors from under 1% to 90% side by side, as the paper plots them
                ax.set_yscale("symlog", linthresh=1)
            for method in _methods(settings):
                points = [(x, cell(settings[s][method])) for x, s in zip(positions, on_axis) if method in settings[s]]
                _draw_method(ax, method, points, scale=100 if error else 1)
            if axis in (TOGETHER, NONE):
                ax.set_xticks(positions, [s.label.replace("together: ", "").replace(", ", "\n") for s in on_axis], fontsize=6)
            ax.set_title(f"{task}: {title}", fontsize=9)
            ax.set_xlabel("learner updates of lag" if axis.startswith("lag") else "strength" if axis not in (TOGETHER, NONE) else "", fontsize=8)
            ax.set_ylabel("greedy error (%)" if error else "final mean50 return", fontsize=8)
            ax.tick_params(labelsize=7)
        _legend_of_every_method(axes[0])
        paths.append(save(fig, out / f"frictions_{str(task).replace(' ', '_').replace('=', '')}.png"))
    paths.append(plot_sizes(sizes_grid(grid), out))
    return [path for path in paths if path is not None]


def plot_sizes(sizes: dict, out: Path) -> Path | None:
    """``frictions_reverse_sizes.png``: for each token-reversal setting trained at several (H, M), the greedy
    error against the task, a line per method with its 95% interval; None where there is no such setting."""
    if not sizes:
        return None
    from torchrl_delight.study.report.figures import pyplot, save

    plt = pyplot()
    fig, axes = plt.subplots(1, len(sizes), figsize=(4.2 * len(sizes), 3.4), squeeze=False, sharey=True)
    for ax, (key, tasks) in zip(axes[0], sizes.items()):
        ax.set_yscale("symlog", linthresh=1)
        for method in _methods(tasks):
            points = [(x, cell(by_method[method])) for x, by_method in enumerate(tasks.values()) if method in by_method]
            _draw_method(ax, method, points, scale=100)
        ax.set_xticks(range(len(tasks)), [task.size for task in tasks], fontsize=7)
        ax.set_title("token reversal by (H, M)\n" + "\n".join(textwrap.wrap(_sizes_title(key), 60)), fontsize=7)
        ax.set_ylabel("greedy error (%)", fontsize=8)
        ax.tick_params(labelsize=7)
    _legend_of_every_method(axes[0])
    return save(fig, out / "frictions_reverse_sizes.png")

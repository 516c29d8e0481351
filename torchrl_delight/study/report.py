"""Tables and figures from finished runs: ``python -m torchrl_delight.study.report <sweep dir> [...] --out results``.

Writes, under ``--out``:

- ``table.md``: the study's Table 3 layout, gated vs vanilla final mean50 as mean +- 95%
  bootstrap CI over seeds, with the study's own numbers and a winner only where the
  intervals separate (rows at the study's setting: eta = 1, raw advantages);
- ``eta_sweep.md`` and ``eta_sweep.png`` where runs at several etas exist: DPG's final
  mean50 against eta with its late gate mean, spread (``gate_std``), gate-surprisal
  correlation and policy entropy, beside the ungated reference;
- ``eta_controls.md`` where the valley's control arms ran (DPG with shuffled surprisals,
  vanilla with the matched entropy bonus): each beside DPG at the same eta, and
  ``gate_spread.png``: the late gate diagnostics and entropy of every arm against eta;
- ``relative_temperature.md`` and ``relative_temperature.png`` where runs with the
  scale-free temperature ran: each relative eta against vanilla on every task setting,
  and how often it wins and loses;
- ``curves_<task>.png``: mean50 over episodes, gated vs vanilla, mean with a CI band;
- ``gate_diagnostics.png`` (and ``gate_diagnostics_eta.png``, per task and advantage
  setting): gate mean and policy entropy over training, as 50-episode trailing means.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from torchrl_delight.study.runlog import METRICS_FILE, read_metrics, read_summary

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
# The study's Table 3: (task, family) -> (delightful, vanilla).
STUDY = {
    ("cartpole", "pg"): (479, 490),
    ("lunarlander", "pg"): (-57.8, -81.8),
    ("acrobot", "pg"): (137, 91),
    ("mountaincar", "pg"): (200, 200),
    ("mountaincar", "dqn"): (102.3, 108.8),
}
TASK_ORDER = ["cartpole", "lunarlander", "acrobot", "mountaincar"]
BOOTSTRAP_SAMPLES = 10_000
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


def find_runs(roots: list[Path]) -> tuple[list[Run], list[str]]:
    """Complete runs under ``roots``, and a warning for each incomplete or unreadable one."""
    runs, warnings = [], []
    for root in roots:
        for metrics_path in sorted(Path(root).rglob(METRICS_FILE)):
            run_dir = metrics_path.parent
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
                        rows=read_metrics(metrics_path),
                        variant=variant_of(cfg["method"]),
                    )
                )
            except (KeyError, TypeError, ValueError, OSError) as error:
                warnings.append(f"warning: skipping {run_dir}: unreadable ({type(error).__name__}: {error})")
    return _without_duplicates(runs, warnings), warnings


def _without_duplicates(runs: list[Run], warnings: list[str]) -> list[Run]:
    """One run per (setting, gate, eta, seed): the same seed twice would shrink the CIs falsely."""
    seen: dict[tuple, Run] = {}
    for run in runs:
        key = (*run.setting, run.variant, run.gated, run.eta if run.tuned else None, run.seed)
        if key in seen:
            warnings.append(f"warning: skipping {run.path}: same setting and seed as {seen[key].path}")
        else:
            seen[key] = run
    return list(seen.values())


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


def rolling_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` episodes, skipping NaNs (episodes without an update)."""
    finite = np.isfinite(values)
    sums = np.cumsum(np.where(finite, values, 0.0))
    counts = np.cumsum(finite)
    sums[window:] = sums[window:] - sums[:-window]
    counts[window:] = counts[window:] - counts[:-window]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def metric_of(env: str):
    return METRICS.get(env, DEFAULT_METRIC)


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


def winner(gated: Cell, vanilla: Cell, higher_is_better: bool, family: str) -> str:
    gated_name = "DPG" if family == "pg" else "D-DQN"
    if gated.low > vanilla.high:
        return gated_name if higher_is_better else "Vanilla"
    if vanilla.low > gated.high:
        return "Vanilla" if higher_is_better else gated_name
    return "no separation"


def _row_label(env: str, family: str, shaping: str) -> str:
    names = {"cartpole": "CartPole", "lunarlander": "LunarLander", "acrobot": "Acrobot", "mountaincar": "MountainCar"}
    label = names.get(env, env)
    if env == "mountaincar":
        label += f" ({'PG' if family == 'pg' else 'DQN'}, {shaping})"
    return label


def _sort_key(setting):
    env, family, shaping, normalize = setting
    return (TASK_ORDER.index(env) if env in TASK_ORDER else 99, env, family != "pg", shaping, normalize)


def study_rows(runs: list[Run], eta: float = 1.0, normalize: bool = False) -> list[dict]:
    """Gated vs vanilla at one eta and advantage setting, one row per task setting."""
    groups = defaultdict(lambda: {"gated": [], "vanilla": []})
    for run in runs:
        if run.normalize != normalize or (run.gated and not math.isclose(run.eta, eta)):
            continue
        groups[run.setting]["gated" if run.gated else "vanilla"].append(run)
    rows = []
    for setting in sorted(groups, key=_sort_key):
        env, family, shaping, _ = setting
        column, label, higher = metric_of(env)
        pair = groups[setting]
        gated = summarize(pair["gated"], column) if pair["gated"] else None
        vanilla = summarize(pair["vanilla"], column) if pair["vanilla"] else None
        rows.append({
            "task": _row_label(env, family, shaping),
            "metric": label + (" (higher is better)" if higher else " (lower is better)"),
            "gated": gated,
            "vanilla": vanilla,
            "study": STUDY.get((env, family)),
            "winner": winner(gated, vanilla, higher, family) if gated and vanilla else "n/a",
        })
    return rows


def table_markdown(rows: list[dict]) -> str:
    lines = [
        "| Environment | Metric | Delightful (ours) | Vanilla (ours) | Study: delightful / vanilla | Winner (95% CIs) |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        study = f"{row['study'][0]} / {row['study'][1]}" if row["study"] else "n/a"
        gated = row["gated"].text() if row["gated"] else "n/a"
        vanilla = row["vanilla"].text() if row["vanilla"] else "n/a"
        lines.append(f"| {row['task']} | {row['metric']} | {gated} | {vanilla} | {study} | {row['winner']} |")
    return "\n".join(lines) + "\n"


def eta_grid(runs: list[Run]) -> dict:
    """(env, shaping, normalize) -> the PG arms of that task setting, each run's final mean50 by eta.

    An entry holds ``"etas"`` ({eta: Cell}, the study's DPG), ``"vanilla"`` (Cell or
    None), ``"variants"`` ({variant: {eta: Cell}}, the control and relative-temperature
    arms) and ``"runs"``, the same layout with the runs themselves.
    """
    grid = defaultdict(lambda: {"etas": defaultdict(list), "vanilla": [], "variants": defaultdict(lambda: defaultdict(list))})
    for run in runs:
        if run.family != "pg":
            continue
        entry = grid[(run.env, run.shaping, run.normalize)]
        if run.variant != STUDY_VARIANT:
            entry["variants"][run.variant][run.eta].append(run)
        elif run.gated:
            entry["etas"][run.eta].append(run)
        else:
            entry["vanilla"].append(run)
    result = {}
    for key, entry in grid.items():
        column = metric_of(key[0])[0]

        def cells(by_eta):
            return {eta: summarize(rs, column) for eta, rs in sorted(by_eta.items())}

        result[key] = {
            "etas": cells(entry["etas"]),
            "vanilla": summarize(entry["vanilla"], column) if entry["vanilla"] else None,
            "variants": {variant: cells(by_eta) for variant, by_eta in sorted(entry["variants"].items())},
            "runs": entry,
        }
    return result


def _grid_order(grid: dict) -> list:
    return sorted(grid, key=lambda key: _sort_key((key[0], "pg", key[1], key[2])))


def _task_label(env: str, shaping: str) -> str:
    return env if shaping == "none" else f"{env} ({shaping})"


def late_mean_over(runs: list[Run], column: str) -> float:
    """``column`` over each run's last episodes, averaged over the runs (seeds)."""
    return float(np.nanmean([r.late_mean(column) for r in runs]))


def _late(runs: list[Run], column: str) -> str:
    value = late_mean_over(runs, column) if runs else math.nan
    return "n/a" if math.isnan(value) else f"{value:.2f}"


def _versus(cell: Cell, vanilla: Cell | None, env: str, name: str) -> str:
    """Which of ``cell`` and the vanilla reference wins where their intervals separate."""
    if vanilla is None:
        return "n/a"
    result = winner(cell, vanilla, metric_of(env)[2], "pg")
    return name if result == "DPG" else result


def eta_markdown(grid: dict) -> str:
    late = f"last {LATE_EPISODES} episodes"
    lines = [
        f"| Environment | Advantage | eta | Delightful final mean50 | vs vanilla | gate_mean, {late} | gate_std, {late} "
        f"| corr(gate, surprisal), {late} | entropy, {late} | Vanilla final mean50 (reference) | vanilla entropy |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key in _grid_order(grid):
        entry, (env, shaping, normalize) = grid[key], key
        if len(entry["etas"]) < 2:
            continue
        runs = entry["runs"]
        vanilla = f"{entry['vanilla'].text()} | {_late(runs['vanilla'], 'entropy')}" if entry["vanilla"] else "n/a | n/a"
        for eta, cell in entry["etas"].items():
            advantage = "standardised" if normalize else "raw"
            diagnostics = " | ".join(_late(runs["etas"][eta], column) for column in ("gate_mean", "gate_std", "gate_surprisal_corr", "entropy"))
            lines.append(f"| {_task_label(env, shaping)} | {advantage} | {eta:g} | {cell.text()} "
                         f"| {_versus(cell, entry['vanilla'], env, 'DPG')} | {diagnostics} | {vanilla} |")
    return "\n".join(lines) + "\n"


# The control arms of the eta valley, in the order the controls table gives them.
CONTROLS = {"shuffled": "DPG, shuffled surprisal", "entropy_matched": "vanilla + matched entropy bonus"}


def controls_markdown(grid: dict) -> str | None:
    """DPG beside its control arms at each eta (final mean50, late entropy; the shuffled
    arm's gate spread and gate-surprisal correlation), with the vanilla reference."""
    late = f"last {LATE_EPISODES}"
    header = ["Environment", "Advantage", "eta", "DPG final mean50", f"DPG entropy, {late}", f"DPG corr(gate, l), {late}"]
    for name in CONTROLS.values():
        header += [f"{name}: final mean50", f"entropy, {late}"]
    header += [f"shuffled gate_std, {late} (DPG's)", f"shuffled corr(gate, l), {late}", "Vanilla final mean50", "vanilla entropy"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for key in _grid_order(grid):
        entry, (env, shaping, normalize) = grid[key], key
        runs, variants = entry["runs"], entry["variants"]
        if not any(v in variants for v in CONTROLS):
            continue
        etas = sorted(set(entry["etas"]).union(*(variants.get(v, {}) for v in CONTROLS)))
        for eta in etas:
            dpg = runs["etas"].get(eta, [])
            row = [_task_label(env, shaping), "standardised" if normalize else "raw", f"{eta:g}",
                   entry["etas"][eta].text() if eta in entry["etas"] else "n/a", _late(dpg, "entropy"), _late(dpg, "gate_surprisal_corr")]
            for variant in CONTROLS:
                cell = variants.get(variant, {}).get(eta)
                row += [cell.text() if cell else "n/a", _late(runs["variants"].get(variant, {}).get(eta, []), "entropy")]
            shuffled = runs["variants"].get("shuffled", {}).get(eta, [])
            row += [f"{_late(shuffled, 'gate_std')} ({_late(dpg, 'gate_std')})", _late(shuffled, "gate_surprisal_corr")]
            row += [entry["vanilla"].text() if entry["vanilla"] else "n/a", _late(runs["vanilla"], "entropy")]
            lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n" if len(lines) > 2 else None


RELATIVE = "relative"


def relative_markdown(grid: dict) -> str | None:
    """Every relative eta against vanilla on each task setting, then each eta's wins and losses."""
    late = f"last {LATE_EPISODES} episodes"
    lines = [
        f"| Environment | Advantage | relative eta | final mean50 | vs vanilla | gate_mean, {late} | gate_std, {late} "
        f"| entropy, {late} | Vanilla final mean50 | Delightful (absolute eta = 1) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    tally = defaultdict(lambda: defaultdict(int))
    for key in _grid_order(grid):
        entry, (env, shaping, normalize) = grid[key], key
        cells = entry["variants"].get(RELATIVE)
        if not cells:
            continue
        absolute = next((cell for eta, cell in entry["etas"].items() if math.isclose(eta, 1.0)), None)
        for eta, cell in cells.items():
            versus = _versus(cell, entry["vanilla"], env, "relative")
            tally[eta][versus] += 1
            diagnostics = " | ".join(_late(entry["runs"]["variants"][RELATIVE][eta], c) for c in ("gate_mean", "gate_std", "entropy"))
            lines.append(f"| {_task_label(env, shaping)} | {'standardised' if normalize else 'raw'} | {eta:g} | {cell.text()} | {versus} "
                         f"| {diagnostics} | {entry['vanilla'].text() if entry['vanilla'] else 'n/a'} | {absolute.text() if absolute else 'n/a'} |")
    if not tally:
        return None
    lines += ["", "| relative eta | task settings | relative wins | vanilla wins | no separation |", "|---|---|---|---|---|"]
    for eta, counts in sorted(tally.items()):
        lines.append(f"| {eta:g} | {sum(counts.values())} | {counts['relative']} | {counts['Vanilla']} | {counts['no separation']} |")
    return "\n".join(lines) + "\n"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curves(runs: list[Run], out: Path) -> list[Path]:
    plt = _pyplot()
    written = []
    by_env = defaultdict(list)
    for run in runs:
        if math.isclose(run.eta, 1.0) or not run.gated:
            if not run.normalize:
                by_env[run.env].append(run)
    for env, env_runs in sorted(by_env.items()):
        column, label, _ = metric_of(env)
        settings = sorted({r.setting for r in env_runs}, key=_sort_key)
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
            ax.set_title(_row_label(*setting[:3]))
            ax.set_xlabel("episode")
            ax.set_ylabel(label)
            ax.legend()
        fig.tight_layout()
        path = out / f"curves_{env}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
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
    panels = [key[:2] for key in _grid_order(grid) if not key[2] and any(True for _ in _arm_series(grid, *key[:2], variants))]
    if not panels:
        return None
    plt = _pyplot()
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
        ax.set_title(_task_label(env, shaping))
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = out / name
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_eta_sweep(grid: dict, out: Path) -> Path | None:
    return _plot_against_eta(grid, out, (STUDY_VARIANT, *CONTROLS), "eta_sweep.png", "eta")


def plot_relative(grid: dict, out: Path) -> Path | None:
    return _plot_against_eta(grid, out, (RELATIVE,), "relative_temperature.png", "relative eta (x the batch's median |chi|)")


SPREAD_COLUMNS = ("gate_mean", "gate_std", "gate_surprisal_corr", "entropy")


def plot_spread(grid: dict, out: Path) -> Path | None:
    """Each arm's late gate mean, spread, gate-surprisal correlation and entropy against eta
    (mean and 95% bootstrap CI over seeds of each run's last-50-episode mean)."""
    variants = (STUDY_VARIANT, *CONTROLS)
    panels = [key[:2] for key in _grid_order(grid)
              if not key[2] and any(v in grid[key]["variants"] for v in CONTROLS)]
    if not panels:
        return None
    plt = _pyplot()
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
            ax.set_title(f"{_task_label(env, shaping)}: {column}, last {LATE_EPISODES} episodes", fontsize=10)
            ax.set_xlabel("eta")
        axes[0][col].legend(fontsize=7)
    fig.tight_layout()
    path = out / "gate_spread.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_diagnostics(runs: list[Run], out: Path, by_eta: bool) -> Path | None:
    """gate_mean and entropy over training for gated runs: per task (eta = 1) or per eta."""
    plt = _pyplot()
    gated = [r for r in runs if r.gated]
    if by_eta:
        groups = defaultdict(list)
        for r in gated:
            if r.family == "pg" and r.shaping == "none":
                groups[((r.env, r.normalize), r.eta)].append(r)
        if len({eta for _, eta in groups}) < 2:
            return None
        panels = sorted({panel for panel, _ in groups}, key=lambda p: _sort_key((p[0], "pg", "none", p[1])))
    else:
        groups = defaultdict(list)
        for r in gated:
            if math.isclose(r.eta, 1.0) and not r.normalize:
                groups[(r.env, r.family, r.shaping)].append(r)
        if not groups:
            return None
        panels = sorted(groups, key=lambda k: _sort_key((*k, False)))
    fig, axes = plt.subplots(2, len(panels), figsize=(5 * len(panels), 6.5), squeeze=False)
    cmap = plt.get_cmap("viridis")
    for col, panel in enumerate(panels):
        if by_eta:
            keys = sorted(k for k in groups if k[0] == panel)
            series = [(f"eta={key[1]:g}", groups[key], cmap(i / max(len(keys) - 1, 1))) for i, key in enumerate(keys)]
            title = f"{panel[0]}, {'standardised' if panel[1] else 'raw'} A"
        else:
            series = [("gated", groups[panel], "tab:blue")]
            title = _row_label(*panel)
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
    fig.tight_layout()
    path = out / ("gate_diagnostics_eta.png" if by_eta else "gate_diagnostics.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def report(roots: list[Path], out: Path) -> dict:
    runs, warnings = find_runs(roots)
    for warning in warnings:
        print(warning, file=sys.stderr)
    if not runs:
        raise SystemExit(f"error: no finished runs under {', '.join(map(str, roots))} (looked for metrics.csv with a complete summary.json)")
    out.mkdir(parents=True, exist_ok=True)
    # The study's own tables and figures read its method only; the control and
    # relative-temperature arms have tables of their own.
    study_runs = [run for run in runs if run.variant == STUDY_VARIANT]
    rows = study_rows(study_runs)
    (out / "table.md").write_text(table_markdown(rows))
    written = [out / "table.md"]
    grid = eta_grid(runs)
    for name, text in (("eta_sweep.md", eta_markdown(grid) if any(len(v["etas"]) > 1 for v in grid.values()) else None),
                       ("eta_controls.md", controls_markdown(grid)),
                       ("relative_temperature.md", relative_markdown(grid))):
        if text is not None:
            (out / name).write_text(text)
            written.append(out / name)
    written += plot_curves(study_runs, out)
    for path in (plot_eta_sweep(grid, out), plot_spread(grid, out), plot_relative(grid, out),
                 plot_diagnostics(study_runs, out, by_eta=False), plot_diagnostics(study_runs, out, by_eta=True)):
        if path is not None:
            written.append(path)
    for path in written:
        print(f"wrote {path}")
    return {"runs": runs, "warnings": warnings, "rows": rows, "grid": grid, "written": written}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_delight.study.report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sweeps", nargs="+", type=Path, help="sweep or run directories to read")
    parser.add_argument("--out", type=Path, default=Path("results"), help="where to write (default: results)")
    args = parser.parse_args(argv)
    missing = [str(p) for p in args.sweeps if not p.is_dir()]
    if missing:
        raise SystemExit(f"error: not a directory: {', '.join(missing)}")
    report(args.sweeps, args.out)


if __name__ == "__main__":
    main()

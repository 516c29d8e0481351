"""Tables and figures from finished runs: ``python -m torchrl_delight.study.report <sweep dir> [...] --out results``.

Writes, under ``--out``:

- ``table.md``: the study's Table 3 layout, gated vs vanilla final mean50 as mean +- 95%
  bootstrap CI over seeds, with the study's own numbers and a winner only where the
  intervals separate (rows at the study's setting: eta = 1, raw advantages);
- ``eta_sweep.md`` and ``eta_sweep.png`` where runs at several etas exist;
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
                    )
                )
            except (KeyError, TypeError, ValueError, OSError) as error:
                warnings.append(f"warning: skipping {run_dir}: unreadable ({type(error).__name__}: {error})")
    return _without_duplicates(runs, warnings), warnings


def _without_duplicates(runs: list[Run], warnings: list[str]) -> list[Run]:
    """One run per (setting, gate, eta, seed): the same seed twice would shrink the CIs falsely."""
    seen: dict[tuple, Run] = {}
    for run in runs:
        key = (*run.setting, run.gated, run.eta if run.gated else None, run.seed)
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
    """(env, normalize) -> {"etas": {eta: Cell}, "vanilla": Cell | None} for PG runs."""
    grid = defaultdict(lambda: {"etas": defaultdict(list), "vanilla": []})
    for run in runs:
        if run.family != "pg" or run.shaping != "none":
            continue
        entry = grid[(run.env, run.normalize)]
        (entry["etas"][run.eta] if run.gated else entry["vanilla"]).append(run)
    result = {}
    for key, entry in grid.items():
        column = metric_of(key[0])[0]
        result[key] = {
            "etas": {eta: summarize(rs, column) for eta, rs in sorted(entry["etas"].items())},
            "vanilla": summarize(entry["vanilla"], column) if entry["vanilla"] else None,
            "runs": entry,
        }
    return result


def late_mean_over(runs: list[Run], column: str) -> float:
    """``column`` over each run's last episodes, averaged over the runs (seeds)."""
    return float(np.nanmean([r.late_mean(column) for r in runs]))


def eta_markdown(grid: dict) -> str:
    lines = [
        f"| Environment | Advantage | eta | Delightful final mean50 | gate_mean, last {LATE_EPISODES} episodes "
        f"| entropy, last {LATE_EPISODES} | Vanilla final mean50 (reference) | vanilla entropy |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (env, normalize), entry in sorted(grid.items(), key=lambda item: (_sort_key((item[0][0], "pg", "none", item[0][1])))):
        runs = entry["runs"]
        vanilla = "n/a | n/a"
        if entry["vanilla"]:
            vanilla = f"{entry['vanilla'].text()} | {late_mean_over(runs['vanilla'], 'entropy'):.2f}"
        for eta, cell in entry["etas"].items():
            advantage = "standardised" if normalize else "raw"
            gate, entropy = (late_mean_over(runs["etas"][eta], column) for column in ("gate_mean", "entropy"))
            lines.append(f"| {env} | {advantage} | {eta:g} | {cell.text()} | {gate:.2f} | {entropy:.2f} | {vanilla} |")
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


def plot_eta_sweep(grid: dict, out: Path) -> Path | None:
    grid = {k: v for k, v in grid.items() if len(v["etas"]) > 1}
    if not grid:
        return None
    plt = _pyplot()
    envs = sorted({env for env, _ in grid}, key=lambda e: _sort_key((e, "pg", "none", False)))
    fig, axes = plt.subplots(1, len(envs), figsize=(6 * len(envs), 4.2), squeeze=False)
    colors = {False: "tab:blue", True: "tab:green"}
    for ax, env in zip(axes[0], envs):
        _, label, higher = metric_of(env)
        for normalize in (False, True):
            entry = grid.get((env, normalize))
            if entry is None:
                continue
            etas = np.array(list(entry["etas"]))
            cells = list(entry["etas"].values())
            name = "standardised A" if normalize else "raw A"
            mean = np.array([c.mean for c in cells])
            ax.errorbar(etas, mean, yerr=[mean - [c.low for c in cells], [c.high for c in cells] - mean],
                        color=colors[normalize], marker="o", capsize=3, label=f"DPG, {name}")
            if entry["vanilla"] is not None:
                v = entry["vanilla"]
                ax.axhspan(v.low, v.high, color=colors[normalize], alpha=0.15)
                ax.axhline(v.mean, color=colors[normalize], linestyle="--", linewidth=1, label=f"vanilla, {name}")
        ax.set_xscale("log")
        ax.set_xlabel("eta")
        ax.set_ylabel(f"final {label} ({'higher' if higher else 'lower'} is better)")
        ax.set_title(env)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "eta_sweep.png"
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
    rows = study_rows(runs)
    (out / "table.md").write_text(table_markdown(rows))
    written = [out / "table.md"]
    grid = eta_grid(runs)
    if any(len(v["etas"]) > 1 for v in grid.values()):
        (out / "eta_sweep.md").write_text(eta_markdown(grid))
        written.append(out / "eta_sweep.md")
    written += plot_curves(runs, out)
    for path in (plot_eta_sweep(grid, out), plot_diagnostics(runs, out, by_eta=False), plot_diagnostics(runs, out, by_eta=True)):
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

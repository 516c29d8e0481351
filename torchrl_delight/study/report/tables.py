"""The report's Markdown tables: the study's Table 3, the eta sweep, its controls, the relative temperature and Delightful DQN's eta sweep."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from torchrl_delight.study.report.runs import LATE_EPISODES, STUDY_VARIANT, Run, metric_of
from torchrl_delight.study.report.stats import Cell, summarize, winner

# The study's Table 3: (task, family) -> (delightful, vanilla).
STUDY = {
    ("cartpole", "pg"): (479, 490),
    ("lunarlander", "pg"): (-57.8, -81.8),
    ("acrobot", "pg"): (137, 91),
    ("mountaincar", "pg"): (200, 200),
    ("mountaincar", "dqn"): (102.3, 108.8),
}


TASK_ORDER = ["cartpole", "lunarlander", "acrobot", "mountaincar"]


def row_label(env: str, family: str, shaping: str) -> str:
    names = {"cartpole": "CartPole", "lunarlander": "LunarLander", "acrobot": "Acrobot", "mountaincar": "MountainCar"}
    label = names.get(env, env)
    if env == "mountaincar":
        label += f" ({'PG' if family == 'pg' else 'DQN'}, {shaping})"
    elif family != "pg":
        label += f" ({family.upper()})"
    return label


def sort_key(setting):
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
    for setting in sorted(groups, key=sort_key):
        env, family, shaping, _ = setting
        column, label, higher = metric_of(env)
        pair = groups[setting]
        gated = summarize(pair["gated"], column) if pair["gated"] else None
        vanilla = summarize(pair["vanilla"], column) if pair["vanilla"] else None
        rows.append({
            "task": row_label(env, family, shaping),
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


def grid_order(grid: dict) -> list:
    return sorted(grid, key=lambda key: sort_key((key[0], "pg", key[1], key[2])))


def task_label(env: str, shaping: str) -> str:
    return env if shaping == "none" else f"{env} ({shaping})"


def late_mean_over(runs: list[Run], column: str) -> float:
    """``column`` over each run's last episodes, averaged over the runs (seeds) that logged it."""
    values = [value for value in (r.late_mean(column) for r in runs) if math.isfinite(value)]
    return float(np.mean(values)) if values else math.nan


def late_text(runs: list[Run], column: str) -> str:
    value = late_mean_over(runs, column) if runs else math.nan
    return "n/a" if math.isnan(value) else f"{value:.2f}"


def verdict(cell: Cell, vanilla: Cell | None, env: str, name: str) -> str:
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
    for key in grid_order(grid):
        entry, (env, shaping, normalize) = grid[key], key
        if len(entry["etas"]) < 2:
            continue
        runs = entry["runs"]
        vanilla = f"{entry['vanilla'].text()} | {late_text(runs['vanilla'], 'entropy')}" if entry["vanilla"] else "n/a | n/a"
        for eta, cell in entry["etas"].items():
            advantage = "standardised" if normalize else "raw"
            diagnostics = " | ".join(late_text(runs["etas"][eta], column) for column in ("gate_mean", "gate_std", "gate_surprisal_corr", "entropy"))
            lines.append(f"| {task_label(env, shaping)} | {advantage} | {eta:g} | {cell.text()} "
                         f"| {verdict(cell, entry['vanilla'], env, 'DPG')} | {diagnostics} | {vanilla} |")
    return "\n".join(lines) + "\n"


def dqn_eta_markdown(runs: list[Run]) -> str | None:
    """Delightful DQN's final mean50 at each eta of a task where it ran at several, beside DQN's."""
    by_task = defaultdict(lambda: {"etas": defaultdict(list), "vanilla": []})
    for run in runs:
        if run.family == "dqn" and run.variant == STUDY_VARIANT:
            entry = by_task[(run.env, run.shaping)]
            (entry["etas"][run.eta] if run.gated else entry["vanilla"]).append(run)
    swept = {key: entry for key, entry in by_task.items() if len(entry["etas"]) > 1}
    if not swept:
        return None
    late = f"last {LATE_EPISODES} episodes"
    lines = [f"| Environment | eta | Delightful DQN final mean50 | vs DQN | gate_mean, {late} | gate_std, {late} | DQN final mean50 (reference) |",
             "|---|---|---|---|---|---|---|"]
    for (env, shaping), entry in sorted(swept.items(), key=lambda item: sort_key((item[0][0], "dqn", item[0][1], False))):
        column, _, higher = metric_of(env)
        vanilla = summarize(entry["vanilla"], column) if entry["vanilla"] else None
        for eta, gated_runs in sorted(entry["etas"].items()):
            cell = summarize(gated_runs, column)
            versus = winner(cell, vanilla, higher, "dqn") if vanilla else "n/a"
            diagnostics = " | ".join(late_text(gated_runs, name) for name in ("gate_mean", "gate_std"))
            lines.append(f"| {task_label(env, shaping)} | {eta:g} | {cell.text()} | {versus} | {diagnostics} "
                         f"| {vanilla.text() if vanilla else 'n/a'} |")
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
    for key in grid_order(grid):
        entry, (env, shaping, normalize) = grid[key], key
        runs, variants = entry["runs"], entry["variants"]
        if not any(v in variants for v in CONTROLS):
            continue
        etas = sorted(set(entry["etas"]).union(*(variants.get(v, {}) for v in CONTROLS)))
        for eta in etas:
            dpg = runs["etas"].get(eta, [])
            row = [task_label(env, shaping), "standardised" if normalize else "raw", f"{eta:g}",
                   entry["etas"][eta].text() if eta in entry["etas"] else "n/a", late_text(dpg, "entropy"), late_text(dpg, "gate_surprisal_corr")]
            for variant in CONTROLS:
                cell = variants.get(variant, {}).get(eta)
                row += [cell.text() if cell else "n/a", late_text(runs["variants"].get(variant, {}).get(eta, []), "entropy")]
            shuffled = runs["variants"].get("shuffled", {}).get(eta, [])
            row += [f"{late_text(shuffled, 'gate_std')} ({late_text(dpg, 'gate_std')})", late_text(shuffled, "gate_surprisal_corr")]
            row += [entry["vanilla"].text() if entry["vanilla"] else "n/a", late_text(runs["vanilla"], "entropy")]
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
    for key in grid_order(grid):
        entry, (env, shaping, normalize) = grid[key], key
        cells = entry["variants"].get(RELATIVE)
        if not cells:
            continue
        absolute = next((cell for eta, cell in entry["etas"].items() if math.isclose(eta, 1.0)), None)
        for eta, cell in cells.items():
            versus = verdict(cell, entry["vanilla"], env, "relative")
            tally[eta][versus] += 1
            diagnostics = " | ".join(late_text(entry["runs"]["variants"][RELATIVE][eta], c) for c in ("gate_mean", "gate_std", "entropy"))
            lines.append(f"| {task_label(env, shaping)} | {'standardised' if normalize else 'raw'} | {eta:g} | {cell.text()} | {versus} "
                         f"| {diagnostics} | {entry['vanilla'].text() if entry['vanilla'] else 'n/a'} | {absolute.text() if absolute else 'n/a'} |")
    if not tally:
        return None
    lines += ["", "| relative eta | task settings | relative wins | vanilla wins | no separation |", "|---|---|---|---|---|"]
    for eta, counts in sorted(tally.items()):
        lines.append(f"| {eta:g} | {sum(counts.values())} | {counts['relative']} | {counts['Vanilla']} | {counts['no separation']} |")
    return "\n".join(lines) + "\n"

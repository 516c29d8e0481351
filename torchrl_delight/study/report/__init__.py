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
- ``dqn_eta_sweep.md`` where Delightful DQN ran at several etas on a task: each eta's final
  mean50 and late gate mean and spread beside DQN's;
- ``continuous.md``, ``continuous_curves.png`` and ``continuous_surprisal.png`` where PPO
  runs exist (the continuous study): DPG, REINFORCE and PPO on each task, a winner only
  where one interval lies above both others', learning curves against env steps, and the
  shares of negative and of clipped surprisals;
- ``ppo_loop.md``, ``ppo_loop_curves.png`` and ``ppo_loop_staleness.png`` where a sweep holds the
  delight gate in PPO's loop (``+experiment=ppo_loop``): PPO, DG at each eta and the vanilla twin at
  PPO's epochs and at one epoch, per task: final mean50 with CIs, DG's verdicts against PPO and
  against the twin with their margins, counts of wins, ties and losses, late gate and staleness
  diagnostics; curves and staleness over training, from the summaries' compact records (no
  metrics.csv needed);
- ``kondo.md`` and ``kondo_frontier.png`` where a sweep holds the Kondo gate (``+experiment=kondo``): per
  task, DG and the Kondo gate at each kept share rho, the final metric with CIs against the backward
  fraction paid, the difference from DG and the verdict; the figure: final metric against rho beside
  DG's band. A Kondo sweep's runs appear in these alone;
- ``frictions.md`` and ``frictions_<task>.png`` where the actor-learner loop ran (``+experiment=frictions``):
  per task, each learner method's final metric (greedy error on digits and token reversal, mean50 return
  on the control tasks) per friction setting with CIs, DG's verdicts against importance weighting, PPO,
  V-trace and the ungated twin with their margins, the late version-lag and staleness diagnostics and
  learner updates a second; a figure per task of the metric against each friction's strength, a line per
  method; where a token-reversal setting ran at several (H, M), a table of it by task and
  ``frictions_reverse_sizes.png``, the error against (H, M);
- ``curves_<task>.png``: mean50 over episodes, gated vs vanilla, mean with a CI band;
- ``gate_diagnostics.png`` (and ``gate_diagnostics_eta.png``, per task and advantage
  setting): gate mean and policy entropy over training, as 50-episode trailing means.
"""


from __future__ import annotations

import argparse
import sys
from pathlib import Path

from torchrl_delight.study.report.continuous import continuous_arms, continuous_markdown, plot_continuous
from torchrl_delight.study.report.kondo import kondo_arms, kondo_markdown, kondo_roots, plot_kondo
from torchrl_delight.study.report.frictions import FAMILY as ACTOR_LEARNER
from torchrl_delight.study.report.frictions import frictions_grid, frictions_markdown, plot_frictions
from torchrl_delight.study.report.figures import plot_curves, plot_diagnostics, plot_eta_sweep, plot_relative, plot_spread
from torchrl_delight.study.report.ppo_loop import loop_roots, plot_ppo_loop, ppo_loop_arms, ppo_loop_markdown
from torchrl_delight.study.report.runs import STUDY_VARIANT, Run, find_runs, metric_of, variant_of
from torchrl_delight.study.report.stats import bootstrap_ci, curve_band, rolling_mean, winner
from torchrl_delight.study.report.tables import (
    controls_markdown, dqn_eta_markdown, eta_grid, eta_markdown, relative_markdown, study_rows, table_markdown,
)

def report(roots: list[Path], out: Path) -> dict:
    runs, warnings = find_runs(roots)
    for warning in warnings:
        print(warning, file=sys.stderr)
    unlogged = sum(not run.rows for run in runs)
    if unlogged:
        print(f"note: {unlogged} of {len(runs)} runs have no metrics.csv: the tables count them, the curves and "
              "diagnostics leave them out (rerun their sweep to regenerate them); the PPO-loop tables and figures read "
              "the summaries alone", file=sys.stderr)
    if not runs:
        raise SystemExit(f"error: no finished runs under {', '.join(map(str, roots))} (looked for run directories with a complete summary.json)")
    out.mkdir(parents=True, exist_ok=True)
    # A Kondo sweep's runs (DG's included) have their own table and figure, and no other.
    kondo = kondo_arms(runs)
    in_kondo = kondo_roots(runs)
    runs = [run for run in runs if run.root not in in_kondo]
    # The actor-learner loop's runs have tables of their own (frictions.md); the others' leave them out.
    friction_grid = frictions_grid(runs)
    runs_elsewhere = [run for run in runs if run.family != ACTOR_LEARNER]
    # The study's own tables and figures read its method only; the control and
    # relative-temperature arms have tables of their own.
    study_runs = [run for run in runs_elsewhere if run.variant == STUDY_VARIANT]
    rows = study_rows(study_runs)
    written = []
    if runs_elsewhere:  # a sweep of the actor-learner loop alone has no study table
        (out / "table.md").write_text(table_markdown(rows))
        written.append(out / "table.md")
    grid = eta_grid(runs_elsewhere)
    # The PPO-loop sweeps' runs have their own tables; their PPO runs are not the continuous study's.
    in_loop = loop_roots(runs_elsewhere)
    continuous_runs = [run for run in runs_elsewhere if run.root not in in_loop]
    loop_arms = ppo_loop_arms(runs_elsewhere)
    for name, text in (("eta_sweep.md", eta_markdown(grid) if any(len(v["etas"]) > 1 for v in grid.values()) else None),
                       ("eta_controls.md", controls_markdown(grid)),
                       ("relative_temperature.md", relative_markdown(grid)),
                       ("dqn_eta_sweep.md", dqn_eta_markdown(study_runs)),
                       ("continuous.md", continuous_markdown(continuous_arms(continuous_runs))),
                       ("ppo_loop.md", ppo_loop_markdown(loop_arms)),
                       ("kondo.md", kondo_markdown(kondo)),
                       ("frictions.md", frictions_markdown(friction_grid))):
        if text is not None:
            (out / name).write_text(text)
            written.append(out / name)
    # Curves need each run's metrics.csv; the tables read its summary.json alone.
    logged = [run for run in study_runs if run.rows]
    written += plot_curves(logged, out)
    written += plot_continuous(continuous_arms([run for run in continuous_runs if run.rows]), out)
    written += plot_ppo_loop(loop_arms, out)  # from the summaries: every run counts
    written += [path for path in (plot_kondo(kondo, out),) if path is not None]
    written += plot_frictions(friction_grid, out)  # so too here
    for path in (plot_eta_sweep(grid, out), plot_spread(grid, out), plot_relative(grid, out),
                 plot_diagnostics(logged, out, by_eta=False), plot_diagnostics(logged, out, by_eta=True)):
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


__all__ = [
    "Run", "bootstrap_ci", "curve_band", "eta_grid", "find_runs", "main", "metric_of", "report", "rolling_mean",
    "study_rows", "variant_of", "winner",
]

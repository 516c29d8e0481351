"""Env steps per second of train.py's pipelines against hand-written loops.

    python benchmarks/throughput.py            # the README's table (about 30 minutes here)
    python benchmarks/throughput.py --quick    # a smoke run with tiny budgets
    python benchmarks/throughput.py --contests process_dqn --repeats 4 --out dqn.json   # one contest

Contenders run in this one process, alternating, ``--repeats`` times: the pipelines
in-process against the plain loops, and whole processes (start-up included) of
``train.py`` against the plain loops' scripts; the order within a round flips every
round, so that neither side always runs first. The multirun contest and the
population contests (``benchmarks/population.py``: whole sweeps as populations
against one run per process) run ``--sweep-repeats`` times: they take minutes a
round. Each figure is the median, each ratio pipeline / baseline (for sweeps,
baseline seconds / contender seconds). Results go to ``benchmarks/results.json``.

Each side runs first in every other round, so with an odd number of rounds one side
runs first once more than the other: where the order matters (in one run here the
whole DQN process that ran second was the faster in each of 3 rounds), an even
``--repeats`` balances it. ``--contests`` picks contests by their pipeline's name
(``process_dqn``: train.py's whole DQN process); with it, no population contest runs
unless ``--population-contests`` names it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:0] = [str(ROOT), str(HERE)]
os.environ.setdefault("RL_WARNINGS", "False")

import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from hydra.core.global_hydra import GlobalHydra  # noqa: E402

import plain_dqn  # noqa: E402
from benchmark_args import Parser, count, json_out, measured  # noqa: E402
import plain_pg  # noqa: E402
import plain_pg_slow  # noqa: E402
import population  # noqa: E402
from torchrl_delight.study.app import run  # noqa: E402
from torchrl_delight.study.runlog import read_metrics  # noqa: E402

# DQN runs 300 episodes (about 30k env steps, half a minute): shorter runs here vary
# by +-20% from one to the next.
FULL = {"pg_episodes": 1000, "dqn_episodes": 300, "pg16_episodes": 1600, "sweep_episodes": 2000, "learning_starts": 1000}
QUICK = {"pg_episodes": 20, "dqn_episodes": 12, "pg16_episodes": 32, "sweep_episodes": 10, "learning_starts": 100,
         "population_episodes": 2}


def job_config(overrides: list[str]):
    """The config train.py would give a job with these overrides (no progress bar, no checkpoints)."""
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=["progress=false", "checkpoint_every=0", *overrides])


def cheetah_actors(frames_per_batch: int):
    """The study's inline cheetah-run actor (``env=dmc_cheetah_run method=async_pg``), built as the loop builds it."""
    import functools

    from torchrl_delight.study.actors import make_actors
    from torchrl_delight.study.envs import describe_env
    from torchrl_delight.study.trainers.actor_learner import acting_policy, make_task

    cfg = job_config(["env=dmc_cheetah_run", "method=async_pg"])
    task = make_task(cfg, describe_env(cfg.env))
    return make_actors("inline", functools.partial(task.make_env, first_reset=0), acting_policy(task, 0.0, 0.0, None),
                       actors=1, frames_per_batch=frames_per_batch, seed=0, asynchronous=False)


def pipeline(overrides: list[str]) -> list[dict]:
    """Run train.py's job in-process; returns its metrics rows."""
    cfg = job_config(overrides)
    with tempfile.TemporaryDirectory() as run_dir:
        run(cfg, Path(run_dir))
        return read_metrics(Path(run_dir) / "metrics.csv")


def rate_after(log: list[tuple[int, float]], warmup_steps: int = 0) -> float:
    """Env steps/s over the episodes that end after ``warmup_steps`` (all of them if 0)."""
    if warmup_steps == 0:
        return log[-1][0] / log[-1][1]
    k = next(i for i, (steps, _) in enumerate(log) if steps >= warmup_steps)
    return (log[-1][0] - log[k][0]) / (log[-1][1] - log[k][1])


def rows_log(rows: list[dict]) -> list[tuple[int, float]]:
    return [(int(r["env_steps"]), float(r["wall_seconds"])) for r in rows]


def contenders(budget: dict) -> dict:
    starts = budget["learning_starts"]
    dqn = ["method=delight_dqn", f"episodes={budget['dqn_episodes']}", f"method.learning_starts={starts}"]
    return {
        "plain_pg": lambda: rate_after([(s, t) for s, t, _ in plain_pg.train(episodes=budget["pg_episodes"])]),
        "plain_pg_slow": lambda: rate_after([(s, t) for s, t, _ in plain_pg_slow.train(episodes=budget["pg_episodes"])]),
        "pipeline_pg": lambda: rate_after(rows_log(pipeline(["method=dpg", f"episodes={budget['pg_episodes']}"]))),
        "pipeline_pg16": lambda: rate_after(
            rows_log(pipeline(["method=dpg", f"episodes={budget['pg16_episodes']}", "episodes_per_batch=16"]))
        ),
        "plain_dqn": lambda: rate_after(
            [(s, t) for s, t, _ in plain_dqn.train(episodes=budget["dqn_episodes"], learning_starts=starts)], starts
        ),
        "pipeline_dqn": lambda: rate_after(rows_log(pipeline(dqn)), starts),
    }


def sweep_seconds(budget: dict, parallel: bool, sweep_dir: Path) -> float:
    command = [
        sys.executable, str(ROOT / "train.py"), "-m", "seed=0,1,2,3", "method=dpg",
        f"episodes={budget['sweep_episodes']}", "progress=false", f"hydra.sweep.dir={sweep_dir}",
    ]
    if parallel:
        command += ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, cwd=ROOT)
    return time.perf_counter() - start


def process_rate(budget: dict, family: str, ours: bool, run_dir: Path) -> float:
    """Env steps per second of a whole process, start-up included: train.py or the plain loop."""
    episodes = budget["pg_episodes"] if family == "pg" else budget["dqn_episodes"]
    if ours:
        method = "dpg" if family == "pg" else f"delight_dqn method.learning_starts={budget['learning_starts']}"
        command = [sys.executable, str(ROOT / "train.py"), *f"method={method}".split(), f"episodes={episodes}",
                   "progress=false", "checkpoint_every=0", f"hydra.run.dir={run_dir}"]
    else:
        command = [sys.executable, str(HERE / f"plain_{family}.py"), str(episodes)]
        if family == "dqn":
            command.append(str(budget["learning_starts"]))
    start = time.perf_counter()
    result = subprocess.run(command, check=True, capture_output=True, text=True, cwd=ROOT)
    seconds = time.perf_counter() - start
    if ours:
        steps = json.loads((run_dir / "summary.json").read_text())["env_steps"]
    else:
        steps = int(result.stdout.split(" env steps")[0].split()[-1])
    return steps / seconds


def machine() -> dict:
    model = platform.processor()
    try:
        model = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    import torchrl

    return {
        "cpu": model, "cores": os.cpu_count(), "python": platform.python_version(),
        "torch": torch.__version__, "torchrl": torchrl.__version__, "platform": platform.platform(),
    }


CONTESTS = [
    ("PG pipeline / plain PG loop (efficient)", "pipeline_pg", "plain_pg", 1.0),
    ("PG pipeline / plain PG loop (slow: Categorical per step, graphs kept)", "pipeline_pg", "plain_pg_slow", 1.0),
    ("DQN pipeline / plain DQN loop", "pipeline_dqn", "plain_dqn", 1.0),
    ("PG, 16 episodes per batch / plain single-env loop (efficient)", "pipeline_pg16", "plain_pg", 3.0),
    ("4-run parallel multirun / sequential", "sweep_parallel", "sweep_sequential", 1.7),
    ("whole process, start-up included: PG train.py / plain PG loop (efficient)", "process_pg", "process_plain_pg", 1.0),
    ("whole process, start-up included: DQN train.py / plain DQN loop", "process_dqn", "process_plain_dqn", 1.0),
]
POPULATION_TARGETS = {("pg", "population.size=16"): 4.0, ("dqn", "population.size=8"): 3.0}
PROCESSES = {
    "process_pg": ("pg", True), "process_plain_pg": ("pg", False),
    "process_dqn": ("dqn", True), "process_plain_dqn": ("dqn", False),
}


def parse_args(argv=None) -> argparse.Namespace:
    parser = Parser(description=__doc__)
    parser.add_argument("--repeats", type=count, default=5, help="rounds of the in-process contests")
    parser.add_argument("--sweep-repeats", type=count, default=3, help="rounds of the multirun contest")
    parser.add_argument("--quick", action="store_true", help="tiny budgets: checks the script, not the speed")
    parser.add_argument("--population-contests", nargs="*", choices=list(population.CONTESTS), default=None,
                        help="which population contests to run (default: all, none with --contests)")
    parser.add_argument("--contests", nargs="+", choices=sorted({ours for _, ours, _, _ in CONTESTS}), default=None,
                        help="only the contests of these pipelines (default: all)")
    parser.add_argument("--out", type=json_out, default=HERE / "results.json")
    return parser.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    stamp = measured("throughput.py", argv)  # the commit it starts at
    if args.population_contests is None:
        args.population_contests = list(population.CONTESTS) if args.contests is None else []
    budget = QUICK if args.quick else FULL
    torch.set_num_threads(1)
    contests = [contest for contest in CONTESTS if args.contests is None or contest[1] in args.contests]
    needed = {name for _, ours, base, _ in contests for name in (ours, base)}
    runs = {name: measure for name, measure in contenders(budget).items() if name in needed}
    processes = [name for name in PROCESSES if name in needed]
    sweeps = [name for name in ("sweep_sequential", "sweep_parallel") if name in needed]
    samples: dict[str, list[float]] = {name: [] for name in [*runs, *sweeps, *processes]}
    with tempfile.TemporaryDirectory() as scratch:
        for repeat in range(max(args.repeats, args.sweep_repeats)):
            flip = (lambda order: order) if repeat % 2 == 0 else (lambda order: order[::-1])
            if repeat < args.repeats:
                for name in flip(list(runs)):
                    samples[name].append(runs[name]())
                    print(f"repeat {repeat + 1}: {name} {samples[name][-1]:.0f} env steps/s", flush=True)
                for name in flip(processes):
                    family, ours = PROCESSES[name]
                    samples[name].append(process_rate(budget, family, ours, Path(scratch) / f"{name}-{repeat}"))
                    print(f"repeat {repeat + 1}: {name} {samples[name][-1]:.0f} env steps/s", flush=True)
            if repeat < args.sweep_repeats and sweeps:
                for parallel, name in flip([(False, "sweep_sequential"), (True, "sweep_parallel")]):
                    seconds = sweep_seconds(budget, parallel, Path(scratch) / f"{name}-{repeat}")
                    samples[name].append(4 * budget["sweep_episodes"] / seconds)  # whole sweep, episodes/s
                    print(f"repeat {repeat + 1}: {name} {seconds:.1f} s", flush=True)
    # The population contests (benchmarks/population.py): whole sweeps, each contender against one run per process.
    populations = {
        name: population.run_contest(name, budget.get("population_episodes"), args.sweep_repeats)
        for name in args.population_contests
    }
    medians = {name: statistics.median(values) for name, values in samples.items()}
    results = {
        "measured": stamp,
        "machine": machine(),
        "budget": budget,
        "repeats": args.repeats,
        "sweep_repeats": args.sweep_repeats,
        "samples": samples,
        "medians": medians,
        "contests": [
            {"contest": title, "ratio": medians[ours] / medians[base], "target": target,
             "pipeline": medians[ours], "baseline": medians[base],
             # each repeat's pipeline over the baseline measured next to it: the spread
             "repeat_ratios": [a / b for a, b in zip(samples[ours], samples[base])]}
            for title, ours, base, target in contests
        ]
        + [
            {"contest": f"{result['title']}, {result['episodes']} episodes: {row['contest']} / one run per process "
                        "(whole sweeps, 2 joblib workers)",
             "ratio": row["speedup"], "target": POPULATION_TARGETS.get((name, row["contest"])),
             "pipeline": row["seconds"], "baseline": result["rows"][0]["seconds"], "repeat_ratios": None}
            for name, result in populations.items()
            for row in result["rows"][1:]
        ],
        "populations": populations,
        "units": "env steps/s (sweeps: episodes/s of the whole sweep)",
    }
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print("\n| contest | pipeline | baseline | ratio | target |\n|---|---|---|---|---|")
    for row in results["contests"]:
        target = f">= {row['target']}" if row["target"] else ""
        print(f"| {row['contest']} | {row['pipeline']:.0f} | {row['baseline']:.0f} | {row['ratio']:.2f} | {target} |")
    print(f"\nwritten to {args.out}")
    return results


if __name__ == "__main__":
    main()

"""Whole-command time of a sweep trained as populations against the same sweep one run per process.

    python benchmarks/population.py                 # 16 CartPole DPG runs (8 etas x 2 seeds), 1000 episodes
    python benchmarks/population.py --episodes 20   # a smoke run

Contenders, each the whole ``python train.py -m ...`` command with the joblib
launcher and 2 workers: ``population.size=1`` (one process per run: the baseline),
``population.size=8`` (two groups, one per worker) and ``population.size=16`` (one
group). ``--repeats`` rounds, the order flipped every round; figures are medians,
ratios baseline / contender. Results go to ``benchmarks/population.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SIZES = {"one run per process": 1, "population.size=8": 8, "population.size=16": 16}


def sweep_seconds(size: int, episodes: int) -> float:
    with tempfile.TemporaryDirectory() as sweep_dir:
        command = [
            sys.executable, str(ROOT / "train.py"), "-m", "seed=0,1", "eta=0.01,0.1,0.3,1,3,10,30,100",
            f"episodes={episodes}", "progress=false", "checkpoint_every=0", "hydra/launcher=joblib",
            "hydra.launcher.n_jobs=2", f"population.size={size}", f"hydra.sweep.dir={sweep_dir}",
        ]
        start = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True, env={**os.environ, "RL_WARNINGS": "False"})
        elapsed = time.perf_counter() - start
        if len(list(Path(sweep_dir).glob("*/summary.json"))) != 16:
            raise RuntimeError(f"population.size={size}: not every run finished")
        return elapsed


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--out", type=Path, default=HERE / "population.json")
    args = parser.parse_args(argv)
    samples = {name: [] for name in SIZES}
    for round_ in range(args.repeats):
        names = list(SIZES) if round_ % 2 == 0 else list(reversed(SIZES))
        for name in names:
            samples[name].append(sweep_seconds(SIZES[name], args.episodes))
            print(f"round {round_ + 1}: {name} {samples[name][-1]:.1f} s", flush=True)
    baseline = statistics.median(samples["one run per process"])
    rows = [
        {"contest": name, "seconds": statistics.median(values), "speedup": baseline / statistics.median(values)}
        for name, values in samples.items()
    ]
    args.out.write_text(json.dumps({"episodes": args.episodes, "samples": samples, "rows": rows}, indent=2) + "\n")
    print("\n| 16 CartPole DPG runs, 2 joblib workers | seconds | speedup |\n|---|---|---|")
    for row in rows:
        print(f"| {row['contest']} | {row['seconds']:.1f} | {row['speedup']:.2f} |")


if __name__ == "__main__":
    main()

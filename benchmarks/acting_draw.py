"""The continuous actor's sampling step: one distribution a step against the actor's own forward and a rescore.

    python benchmarks/acting_draw.py                 # 7 rounds
    python benchmarks/acting_draw.py --rounds 2      # a smoke run

The actor-learner loop's continuous actor (``trainers.actor_learner.RescoredActor``) records
the log-probability that the learner computes of the stored action. Sampling, it draws from
one distribution (``RescoredActor.draw``); the straightforward way, which it takes for every
other exploration type, runs the TorchRL actor's own forward, then scores the action with a
distribution built afresh (``forward_then_rescore``). Two copies of the study's inline
cheetah-run actor (``method=async_pg``, the same weights and seeds), one on each path, each
collect one 256-step rollout a round, side by side, the order flipped every round, with the
loop's pandas recording (``trainers.runtime.absent_modules_recorded``) on. Both see the same
states, so each round checks that their batches are equal bitwise. The time is the process's
CPU time (``time.process_time``, one torch thread): the work done, which other processes on
the cores do not stretch as they stretch the wall clock. Medians over rounds. Results go to
``benchmarks/acting_draw.json``.
"""

from __future__ import annotations

import contextlib
import json
import statistics
import sys
import time
from pathlib import Path

from benchmark_args import Parser, count, json_out, measured

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:0] = [str(ROOT), str(HERE)]
FRAMES = 256  # one rollout of cheetah-run's actor-learner loop
SIDES = ("forward_then_rescore", "draw")


def parse_args(argv=None):
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=count, default=7)
    parser.add_argument("--out", type=json_out, default=HERE / "acting_draw.json")
    return parser.parse_args(argv)


@contextlib.contextmanager
def sampling_by(side: str):
    """``RescoredActor``'s sampling step taken as ``side`` (``draw``: as the loop takes it)."""
    from torchrl_delight.study.trainers.actor_learner import RescoredActor

    own = RescoredActor.draw
    RescoredActor.draw = own if side == "draw" else RescoredActor.forward_then_rescore
    try:
        yield
    finally:
        RescoredActor.draw = own


def main(argv=None) -> dict:
    args = parse_args(argv)
    stamp = measured("acting_draw.py", argv)
    import torch
    from throughput import cheetah_actors

    from torchrl_delight.study.trainers.runtime import absent_modules_recorded

    torch.set_num_threads(1)
    actors = {}
    for side in SIDES:
        torch.manual_seed(0)  # the same weights for both
        actors[side] = cheetah_actors(FRAMES)
    samples, equal = {side: [] for side in SIDES}, []
    try:
        with absent_modules_recorded():
            for round_ in range(args.rounds + 1):  # round 0 warms both up
                batches = {}
                for side in SIDES if round_ % 2 == 0 else SIDES[::-1]:
                    with sampling_by(side):
                        start = time.process_time()
                        batches[side] = actors[side].collect()
                        seconds = time.process_time() - start
                    if round_:
                        samples[side].append(seconds / FRAMES * 1e6)
                equal.append(bool((batches["draw"] == batches["forward_then_rescore"]).all()))
    finally:
        for collector in actors.values():
            collector.shutdown()
    medians = {side: statistics.median(values) for side, values in samples.items()}
    results = {"measured": stamp, "rounds": args.rounds, "batches_equal": all(equal), "samples_us": samples,
               "medians_us": medians, "ratio": medians["forward_then_rescore"] / medians["draw"]}
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"batches equal bitwise in every round: {all(equal)}\n")
    print("| the actor's collection, CPU time an env step (us) | forward, then a rescore | one distribution (draw) | ratio |")
    print("|---|---|---|---|")
    print(f"| cheetah-run, inline, 256 steps a round | {medians['forward_then_rescore']:.1f} | {medians['draw']:.1f} "
          f"| {results['ratio']:.2f} |")
    print(f"\nwritten to {args.out}")
    return results


if __name__ == "__main__":
    main()

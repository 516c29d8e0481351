"""TensorDict's probe for pandas: what it costs a TensorDictModule output, and an actor step.

    python benchmarks/pandas_probe.py                 # 7 rounds
    python benchmarks/pandas_probe.py --rounds 2      # a smoke run

TensorDict 0.14's ``TensorDict.from_any``, which a TensorDictModule calls for each tensor it
writes, asks ``importlib.util.find_spec("pandas")`` every time; where pandas is not
installed, the training loop records it as absent (``trainers.runtime.absent_modules_recorded``).
Rows, each side by side in every round (the order flipped every round), medians over rounds:

- ``from_any`` of one tensor, asked (pandas neither installed nor recorded) and recorded;
- how many ``from_any`` calls an actor step of the study's cheetah-run actor makes (the
  actor-learner loop's inline actor, ``method=async_pg``, one 256-step rollout);
- that actor's collection, microseconds an env step, asked and recorded.

Results go to ``benchmarks/pandas_probe.json``. One torch thread. Where pandas is installed
there is nothing to record, and the script says so and stops.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import statistics
import sys
import time
import timeit
from pathlib import Path

from benchmark_args import Parser, count, json_out, measured

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:0] = [str(ROOT), str(HERE)]
FRAMES = 256  # one rollout of cheetah-run's actor-learner loop


def parse_args(argv=None):
    parser = Parser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=count, default=7)
    parser.add_argument("--out", type=json_out, default=HERE / "pandas_probe.json")
    return parser.parse_args(argv)


def from_any_calls(actors) -> float:
    """``TensorDict.from_any`` calls an env step of one collection."""
    from tensordict import TensorDict

    own = TensorDict.__dict__.get("from_any")  # None: TensorDictBase's, which TensorDict inherits
    original, calls = TensorDict.from_any, [0]  # bound to TensorDict: what TensorDictModule calls

    def counted(*args, **kwargs):
        calls[0] += 1
        return original(*args, **kwargs)

    TensorDict.from_any = counted
    try:
        actors.collect()
    finally:
        if own is None:
            del TensorDict.from_any
        else:
            TensorDict.from_any = own
    return calls[0] / FRAMES


def main(argv=None) -> dict:
    args = parse_args(argv)
    stamp = measured("pandas_probe.py", argv)
    if "pandas" in sys.modules or importlib.util.find_spec("pandas") is not None:
        print("pandas is installed here: TensorDict's probe finds it, and there is nothing to record")
        return {}
    import torch
    from tensordict import TensorDict
    from throughput import cheetah_actors

    from torchrl_delight.study.trainers.runtime import absent_modules_recorded

    torch.set_num_threads(1)
    tensor, actors = torch.zeros(6), cheetah_actors(FRAMES)
    actors.collect()  # warm
    samples = {"from_any_us": {"asked": [], "recorded": []}, "step_us": {"asked": [], "recorded": []}}
    try:
        calls = from_any_calls(actors)
        for round_ in range(args.rounds):
            for side in ("asked", "recorded") if round_ % 2 == 0 else ("recorded", "asked"):
                with absent_modules_recorded() if side == "recorded" else contextlib.nullcontext():  # the loop's own
                    samples["from_any_us"][side].append(timeit.timeit(lambda: TensorDict.from_any(tensor), number=2000) / 2000 * 1e6)
                    start = time.perf_counter()
                    actors.collect()
                    samples["step_us"][side].append((time.perf_counter() - start) / FRAMES * 1e6)
    finally:
        actors.shutdown()
    medians = {row: {side: statistics.median(values) for side, values in sides.items()} for row, sides in samples.items()}
    results = {"measured": stamp, "rounds": args.rounds, "from_any_calls_a_step": calls, "samples": samples, "medians": medians}
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"{calls:.1f} TensorDict.from_any calls an env step of the cheetah-run actor\n")
    print("| row | pandas asked for | recorded absent | ratio |\n|---|---|---|---|")
    for row, label in (("from_any_us", "`TensorDict.from_any` of a tensor (us)"), ("step_us", "the actor's collection, an env step (us)")):
        asked, recorded = medians[row]["asked"], medians[row]["recorded"]
        print(f"| {label} | {asked:.1f} | {recorded:.1f} | {asked / recorded:.2f} |")
    print(f"\nwritten to {args.out}")
    return results


if __name__ == "__main__":
    main()

"""Where a train.py run spends its time, in microseconds per env step.

    python benchmarks/profile_steps.py            # CartPole, DPG and Delightful DQN
    python benchmarks/profile_steps.py --episodes 100 --dqn-episodes 100

Each component is timed by wrapping the function that does it (perf_counter around
every call); "other" is the rest of the run (the loop itself, bookkeeping).
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE.parent), str(HERE)]
os.environ.setdefault("RL_WARNINGS", "False")

import gymnasium  # noqa: E402
import torch  # noqa: E402

from throughput import pipeline  # noqa: E402
from torchrl_delight.objectives import dqn, reinforce  # noqa: E402
from torchrl_delight.study import collectors, replay, runlog  # noqa: E402
from torchrl_delight.study.collectors import episodes  # noqa: E402
from torchrl_delight.study.envs import slots  # noqa: E402
from torchrl_delight.study.trainers import optim  # noqa: E402

SPENT: dict[str, float] = defaultdict(float)


def timed(owner, name: str, label: str):
    original = getattr(owner, name)

    @functools.wraps(original)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            SPENT[label] += time.perf_counter() - start

    setattr(owner, name, wrapper)
    return original


def instrument() -> None:
    timed(gymnasium.wrappers.TimeLimit, "step", "env.step (Gymnasium)")
    timed(gymnasium.wrappers.TimeLimit, "reset", "env.reset")
    timed(slots.CartPoleSlots, "step", "env.step (CartPole slots, compiled dynamics)")
    timed(collectors.EpsilonGreedy, "__call__", "acting (Q forward, epsilon-greedy)")
    timed(episodes, "nested_tensordict", "building the episode TensorDict")
    timed(replay.TransitionBuffer, "add_steps", "replay add")
    timed(replay.TransitionBuffer, "sample", "replay sample (TensorDict batch)")
    timed(reinforce.DelightReinforceLoss, "forward", "loss forward")
    timed(dqn.DelightDQNLoss, "forward", "loss forward")
    timed(torch.Tensor, "backward", "backward")
    timed(optim.MemberAdam, "step", "Adam step")
    timed(runlog.MetricsLog, "log", "metrics.csv row")
    # policy forward inside the episode collector: the function it acts with
    original = collectors.FastEpisodeCollector.collect

    def collect(self, *args, **kwargs):
        if not getattr(self, "_timed", False):
            forward = self.policy

            def timed_forward(*args, **kwargs):
                start = time.perf_counter()
                try:
                    return forward(*args, **kwargs)
                finally:
                    SPENT["policy forward (logits, NumPy)"] += time.perf_counter() - start

            self.policy, self._timed = timed_forward, True
        return original(self, *args, **kwargs)

    collectors.FastEpisodeCollector.collect = collect


def profile(overrides: list[str]) -> None:
    SPENT.clear()
    rows = pipeline(overrides)
    steps, seconds = int(rows[-1]["env_steps"]), float(rows[-1]["wall_seconds"])
    print(f"\n{' '.join(overrides)}: {steps} env steps in {seconds:.2f} s = {steps / seconds:.0f} steps/s")
    print(f"{'component':45s} {'us/step':>8s} {'share':>6s}")
    for label, spent in sorted(SPENT.items(), key=lambda item: -item[1]):
        if label != "env.reset":
            print(f"{label:45s} {spent / steps * 1e6:8.1f} {spent / seconds:6.1%}")
    other = seconds - sum(v for k, v in SPENT.items())
    print(f"{'other (loop, env.reset, bookkeeping)':45s} {other / steps * 1e6:8.1f} {other / seconds:6.1%}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=400, help="DPG episodes")
    parser.add_argument("--dqn-episodes", type=int, default=150, help="Delightful DQN episodes")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    instrument()
    profile(["method=dpg", f"episodes={args.episodes}"])
    profile(["method=delight_dqn", f"episodes={args.dqn_episodes}"])


if __name__ == "__main__":
    main()

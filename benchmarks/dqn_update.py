"""Cost of one DQN gradient step (forward + backward + Adam), batch 64, 128 units, one thread.

    python benchmarks/dqn_update.py                  # every row
    python benchmarks/dqn_update.py --rows study     # the study's loss against the library's only

The same math in plain torch (as ``benchmarks/plain_dqn.py`` writes it), TorchRL's
``DQNLoss`` and ``DelightDQNLoss`` (with and without its diagnostics), all with
``torch.optim.Adam``'s default step; then plain torch with torch's fused Adam,
``DelightDQNLoss`` without diagnostics with torch's fused Adam; and train.py's update
(stacked Q-network, ``group_dims=1``, ``MemberAdam``, no diagnostics, a batch from the
study's replay) for a population of 1 and of 8 (whose rows are per member), once with
the study's loss (``StudyDQNLoss``, what train.py builds) and once with the library's
``DelightDQNLoss`` with the same settings. Alternated, the order flipped every round, 7
rounds of 500 updates; prints medians in microseconds, ratios to the first row, and the
study loss's time as a share of the library loss's (the median of the rounds' ratios).
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("RL_WARNINGS", "False")

import torch  # noqa: E402
from tensordict import TensorDict  # noqa: E402
from torch import nn  # noqa: E402
from torchrl.data import Categorical  # noqa: E402
from torchrl.modules import QValueActor  # noqa: E402
from torchrl.objectives import DQNLoss  # noqa: E402

from torchrl_delight import DelightDQNLoss  # noqa: E402
from torchrl_delight.study.modules import make_q_network  # noqa: E402
from torchrl_delight.study.replay import TransitionBuffer  # noqa: E402
from torchrl_delight.study.trainers.losses import StudyDQNLoss  # noqa: E402
from torchrl_delight.study.trainers.optim import MemberAdam, clear_grads  # noqa: E402

BATCH, HIDDEN, GAMMA = 64, 128, 0.99


def batch() -> TensorDict:
    return TensorDict(
        {
            "observation": torch.randn(BATCH, 4),
            "action": torch.randint(0, 2, (BATCH,)),
            "next": {
                "observation": torch.randn(BATCH, 4),
                "reward": torch.randn(BATCH, 1),
                "done": torch.zeros(BATCH, 1, dtype=torch.bool),
                "terminated": torch.zeros(BATCH, 1, dtype=torch.bool),
            },
        },
        [BATCH],
    )


def net() -> nn.Module:
    return nn.Sequential(nn.Linear(4, HIDDEN), nn.ReLU(), nn.Linear(HIDDEN, 2))


def fused_adam(params, **kwargs):
    return torch.optim.Adam(params, fused=True, **kwargs)


def torchrl_step(loss_class, optimizer_class=torch.optim.Adam, **kwargs):
    loss = loss_class(QValueActor(net(), in_keys=["observation"], spec=Categorical(2)),
                      double_dqn=True, delay_value=True, action_space="categorical", **kwargs)
    loss.make_value_estimator(gamma=GAMMA)
    optimizer = optimizer_class(loss.parameters(), lr=1e-3)
    data = batch()

    def step():
        out = loss(data)
        optimizer.zero_grad()
        out["loss"].backward()
        optimizer.step()

    return step


def replay_batch(members: int) -> TensorDict:
    """A ``[members, BATCH]`` batch from the study's replay, filled with random CartPole-shaped transitions."""
    buffer = TransitionBuffer(1000, 4, seeds=list(range(members)))
    generator = torch.Generator().manual_seed(0)
    for t in range(1000):
        for k in range(members):
            obs, next_obs = torch.randn(2, 4, generator=generator).numpy()
            buffer.add(k, obs, t % 2, 1.0, next_obs, t % 50 == 49, False)
    return buffer.sample(BATCH)


def population_step(members: int, loss_class=StudyDQNLoss):
    """train.py's update of ``members`` runs at once (a solo run is a population of one), with ``loss_class``."""
    loss = loss_class(make_q_network(4, 2, HIDDEN, list(range(members))), double_dqn=True, delay_value=True,
                      action_space="categorical", diagnostics=False, group_dims=1,
                      eta=torch.ones(members), threshold=0.0)
    loss.make_value_estimator(gamma=GAMMA)
    loss.loss_mask_key = None
    optimizer = MemberAdam([(loss.parameters(), 1e-3)], members)
    data = replay_batch(members)

    def step():  # as trainers/dqn.py's gradient step, every member learning
        out = loss(data)
        clear_grads(optimizer)
        out.get("loss").sum().backward()
        optimizer.step()

    return step


def plain_step(optimizer_class=torch.optim.Adam):
    q = net()
    target = copy.deepcopy(q)
    optimizer = optimizer_class(q.parameters(), lr=1e-3)
    data = batch()
    obs, action, next_obs = data["observation"], data["action"], data["next", "observation"]
    reward, terminated = data["next", "reward"].squeeze(-1), data["next", "terminated"].squeeze(-1)

    def step():
        q_all = q(obs)
        q_taken = q_all.gather(1, action[:, None]).squeeze(1)
        with torch.no_grad():
            next_action = q(next_obs).argmax(1, keepdim=True)
            y = reward + GAMMA * (~terminated) * target(next_obs).gather(1, next_action).squeeze(1)
            surprisal = -torch.log_softmax(q_all, 1).gather(1, action[:, None]).squeeze(1)
            gate = torch.sigmoid((q_taken - y).abs() * surprisal)
        loss = (gate * (q_taken - y) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()

    return step


PAIRS = [  # (library row, study row, members)
    ("library loss (1 member)", "train.py's update (1 member)", 1),
    ("library loss (8 members)", "train.py's update (8 members)", 8),
]


def main(argv=None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rows", choices=["all", "study"], default="all")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--updates", type=int, default=500, help="timed updates per round and row")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    steps = {}
    if args.rows == "all":
        steps.update({
            "plain torch": plain_step(),
            "plain torch, fused Adam": plain_step(fused_adam),
            "TorchRL DQNLoss": torchrl_step(DQNLoss),
            "DelightDQNLoss": torchrl_step(DelightDQNLoss),
            "  no diagnostics": torchrl_step(DelightDQNLoss, diagnostics=False),
            "  no diagnostics, fused Adam": torchrl_step(DelightDQNLoss, fused_adam, diagnostics=False),
        })
    for library, study, members in PAIRS:
        steps[library] = population_step(members, DelightDQNLoss)
        steps[study] = population_step(members, StudyDQNLoss)
    samples = {name: [] for name in steps}
    for round_index in range(args.rounds):
        order = list(steps.items())
        for name, step in order if round_index % 2 == 0 else order[::-1]:  # neither end always runs first
            for _ in range(max(args.updates // 10, 5)):
                step()
            start = time.perf_counter()
            for _ in range(args.updates):
                step()
            samples[name].append((time.perf_counter() - start) / args.updates * 1e6)
    for library, study, members in PAIRS:  # per member
        for name in (library, study):
            samples[name] = [v / members for v in samples[name]]
    first = next(iter(samples))
    base = statistics.median(samples[first])
    medians = {}
    for name, values in samples.items():
        medians[name] = median = statistics.median(values)
        print(f"{name:30s} {median:7.0f} us/update   x{median / base:.2f} of {first}")
    for library, study, members in PAIRS:
        ratios = [s / lib for s, lib in zip(samples[study], samples[library])]
        print(f"study / library loss, {members} member(s): x{statistics.median(ratios):.2f} "
              f"(rounds: {', '.join(f'{r:.2f}' for r in ratios)})")
        medians[f"ratio {members}"] = statistics.median(ratios)
    return medians


if __name__ == "__main__":
    main()

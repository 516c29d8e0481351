"""Cost of one DQN gradient step (forward + backward + Adam), batch 64, 128 units, one thread.

    python benchmarks/dqn_update.py

The same math in plain torch (as ``benchmarks/plain_dqn.py`` writes it), TorchRL's
``DQNLoss`` and ``DelightDQNLoss`` (with and without its diagnostics), all with
``torch.optim.Adam``'s default step; then plain torch with torch's fused Adam,
``DelightDQNLoss`` without diagnostics with torch's fused Adam, and train.py's update
(stacked Q-network, ``group_dims=1``, ``MemberAdam``) for a population of 1 and of 8
(whose row is per member). Alternated, the order flipped every round, 7 rounds of 500
updates; prints medians in microseconds and ratios to the first.
"""

from __future__ import annotations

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
from torchrl_delight.study.trainers.dqn import gradient_step  # noqa: E402
from torchrl_delight.study.trainers.optim import MemberAdam  # noqa: E402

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


def population_step(members: int):
    """train.py's update of ``members`` runs at once (a solo run is a population of one)."""
    loss = DelightDQNLoss(make_q_network(4, 2, HIDDEN, list(range(members))), double_dqn=True, delay_value=True,
                          action_space="categorical", diagnostics=False, group_dims=1,
                          eta=torch.ones(members), threshold=torch.zeros(members))
    loss.make_value_estimator(gamma=GAMMA)
    loss.loss_mask_key = None
    optimizer = MemberAdam([(loss.parameters(), 1e-3)], members)
    data = torch.stack([batch() for _ in range(members)])
    learning = [True] * members
    return lambda: gradient_step(loss, optimizer, data, learning)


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


def main() -> None:
    torch.set_num_threads(1)
    steps = {
        "plain torch": plain_step(),
        "plain torch, fused Adam": plain_step(fused_adam),
        "TorchRL DQNLoss": torchrl_step(DQNLoss),
        "DelightDQNLoss": torchrl_step(DelightDQNLoss),
        "  no diagnostics": torchrl_step(DelightDQNLoss, diagnostics=False),
        "  no diagnostics, fused Adam": torchrl_step(DelightDQNLoss, fused_adam, diagnostics=False),
        "train.py's update (1 member)": population_step(1),
        "train.py's update (8 members)": population_step(8),
    }
    samples = {name: [] for name in steps}
    for round_index in range(7):
        order = list(steps.items())
        for name, step in order if round_index % 2 == 0 else order[::-1]:  # neither end always runs first
            for _ in range(50):
                step()
            start = time.perf_counter()
            for _ in range(500):
                step()
            samples[name].append((time.perf_counter() - start) / 500 * 1e6)
    base = statistics.median(samples["plain torch"])
    samples["train.py's update (8 members)"] = [v / 8 for v in samples["train.py's update (8 members)"]]  # per member
    for name, values in samples.items():
        median = statistics.median(values)
        print(f"{name:28s} {median:7.0f} us/update   x{median / base:.2f} of plain torch")


if __name__ == "__main__":
    main()

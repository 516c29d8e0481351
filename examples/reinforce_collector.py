"""Delight-gated REINFORCE (actor-critic) on CartPole-v1 in a plain TorchRL pipeline.

The pieces are TorchRL's own: a ``GymEnv`` with a ``RewardSum`` transform, a
``ProbabilisticActor`` and a ``ValueOperator``, a ``Collector`` that hands over
whole episodes, and ``DelightReinforceLoss`` in place of ``ReinforceLoss``. With
TD(1) on complete episodes the value targets are Monte-Carlo returns, so the
advantage is ``G_t - V(s_t)``; the gate then weights each policy-gradient term by
``sigmoid(A * l / eta)``, ``l = -log pi(a|s)``.

    python examples/reinforce_collector.py                 # the gated run (eta=1)
    python examples/reinforce_collector.py --gate none     # plain actor-critic REINFORCE
    python examples/reinforce_collector.py --episodes 20   # a quick look
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("RL_WARNINGS", "False")

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torch.distributions import Categorical
from torchrl.collectors import Collector
from torchrl.envs import GymEnv, RewardSum, TransformedEnv
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import ValueEstimators

from torchrl_delight import DelightReinforceLoss


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=250, help="training budget, in episodes")
    parser.add_argument("--eta", type=float, default=1.0, help="gate temperature")
    parser.add_argument("--gate", choices=("sigmoid", "hard", "none"), default="sigmoid")
    parser.add_argument("--episodes-per-batch", type=int, default=1, help="whole episodes per update")
    parser.add_argument("--gamma", type=float, default=0.99)
    parser.add_argument("--lr", type=float, default=3e-3)
    parser.add_argument("--hidden", type=int, default=128)
    parser.add_argument("--log-every", type=int, default=50, help="print a line every this many episodes")
    parser.add_argument("--window", type=int, default=50, help="episodes in the final mean return")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    return parser.parse_args(argv)


def make_env(seed: int) -> TransformedEnv:
    # Integer actions match the Categorical actor; RewardSum records each episode's return for logging.
    env = TransformedEnv(GymEnv("CartPole-v1", categorical_action_encoding=True), RewardSum())
    env.set_seed(seed)
    return env


def mlp(n_in: int, hidden: int, n_out: int) -> nn.Module:
    return nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, n_out))


def make_actor(env, hidden: int) -> ProbabilisticActor:
    n_obs = env.observation_spec["observation"].shape[-1]
    n_actions = env.action_spec.space.n
    logits = TensorDictModule(mlp(n_obs, hidden, n_actions), in_keys=["observation"], out_keys=["logits"])
    # return_log_prob stores log pi(a|s) at collection time; the loss recomputes it under the current weights.
    return ProbabilisticActor(
        logits, in_keys=["logits"], distribution_class=Categorical, spec=env.action_spec, return_log_prob=True
    )


def make_critic(env, hidden: int) -> ValueOperator:
    n_obs = env.observation_spec["observation"].shape[-1]
    return ValueOperator(mlp(n_obs, hidden, 1), in_keys=["observation"])


def make_loss(actor, critic, eta: float, gate: str, gamma: float) -> DelightReinforceLoss:
    loss = DelightReinforceLoss(actor, critic, eta=eta, gate=gate, loss_critic_type="l2")
    # ReinforceLoss defaults to GAE; TD(1) on whole episodes gives Monte-Carlo returns instead.
    loss.make_value_estimator(ValueEstimators.TD1, gamma=gamma)
    return loss


def make_collector(env, actor, episodes_per_batch: int) -> Collector:
    # trajs_per_batch with traj_format="cat": each batch is that many complete episodes, end to end,
    # so every return is computed over a finished episode (or one cut at CartPole's 500-step limit).
    return Collector(
        env,
        actor,
        frames_per_batch=1,
        trajs_per_batch=episodes_per_batch,
        traj_format="cat",
        total_frames=-1,
        auto_register_policy_transforms=False,
    )


def update(loss: DelightReinforceLoss, optimizer: torch.optim.Optimizer, batch):
    """One gradient step of actor and critic on ``batch``; returns the loss outputs, detached."""
    out = loss(batch)
    optimizer.zero_grad(set_to_none=True)
    (out["loss_actor"] + out["loss_value"]).backward()
    optimizer.step()
    return out.detach()


def episode_returns(batch) -> list[float]:
    done = batch["next", "done"].squeeze(-1)
    return batch["next", "episode_reward"].squeeze(-1)[done].tolist()


def main(argv=None) -> float:
    args = parse_args(argv)
    # Networks this small run fastest on one thread; more only add synchronisation per step.
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    env = make_env(args.seed)
    actor, critic = make_actor(env, args.hidden), make_critic(env, args.hidden)
    loss = make_loss(actor, critic, args.eta, args.gate, args.gamma)
    optimizer = torch.optim.Adam(loss.parameters(), lr=args.lr)
    collector = make_collector(env, actor, args.episodes_per_batch)

    returns: list[float] = []
    start = time.perf_counter()
    next_log = args.log_every
    for batch in collector:
        stats = update(loss, optimizer, batch)
        returns.extend(episode_returns(batch))
        if len(returns) >= next_log:
            recent = returns[-args.window :]
            print(
                f"episode {len(returns):5d}  mean return {sum(recent) / len(recent):6.1f}  "
                f"gate_mean {stats['gate_mean'].item():.3f}  entropy {stats['entropy'].item():.3f}  "
                f"{time.perf_counter() - start:5.1f} s",
                flush=True,
            )
            next_log = (len(returns) // args.log_every + 1) * args.log_every  # a batch may cross several
        if len(returns) >= args.episodes:
            break
    collector.shutdown()

    recent = returns[-args.window :]
    final = sum(recent) / len(recent) if recent else math.nan
    print(
        f"final: mean return of the last {len(recent)} episodes {final:.1f} "
        f"({len(returns)} episodes, {time.perf_counter() - start:.1f} s)"
    )
    return final


if __name__ == "__main__":
    main()

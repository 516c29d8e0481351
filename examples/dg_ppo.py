"""The delight gate in PPO's loop on CartPole-v1, in a plain TorchRL pipeline.

PPO's loop with PPO's actor term swapped for the delight-gated policy gradient: a
``Collector`` hands over fixed-length rollouts of ``--frames-per-batch`` steps; each
rollout is trained on for ``--epochs`` epochs, with TorchRL's ``GAE`` recomputed at
the start of every epoch (under the critic as it is then) and the rollout cut into
shuffled minibatches by a ``ReplayBuffer`` with ``SamplerWithoutReplacement``. On each
minibatch ``DelightReinforceLoss`` standardises the GAE advantage and minimises
``-w A log pi(a|s)``, ``w = sigmoid(A * l / eta)`` detached, ``l = -log pi(a|s)`` under
the current policy: no importance ratio and no clipping. The critic is fitted to GAE's
value target (squared error), and Adam steps with each network's gradient clipped.

    python examples/dg_ppo.py                  # the gated run (eta=1)
    python examples/dg_ppo.py --gate none      # the plain policy gradient in PPO's loop
    python examples/dg_ppo.py --frames 5000    # a quick look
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
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import GymEnv, RewardSum, TransformedEnv
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives.value import GAE

from torchrl_delight import DelightReinforceLoss


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=30_720, help="training budget, in environment steps")
    parser.add_argument("--eta", type=float, default=1.0, help="gate temperature")
    parser.add_argument("--gate", choices=("sigmoid", "hard", "none"), default="sigmoid")
    parser.add_argument("--frames-per-batch", type=int, default=512, help="environment steps per rollout")
    parser.add_argument("--epochs", type=int, default=4, help="passes over each rollout")
    parser.add_argument("--minibatch-size", type=int, default=128)
    parser.add_argument("--gamma", type=float, default=0.99)
    parser.add_argument("--lmbda", type=float, default=0.95, help="GAE's lambda")
    parser.add_argument("--lr", type=float, default=3e-3)
    parser.add_argument("--critic-coef", type=float, default=0.5, help="weight of the critic's squared error")
    parser.add_argument("--max-grad-norm", type=float, default=0.5)
    parser.add_argument("--hidden", type=int, default=64)
    parser.add_argument("--log-every", type=int, default=5_120, help="print a line every this many steps")
    parser.add_argument("--window", type=int, default=20, help="episodes in the final mean return")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    return parser.parse_args(argv)


def make_env(seed: int) -> TransformedEnv:
    # Integer actions match the Categorical actor; RewardSum records each episode's return for logging.
    env = TransformedEnv(GymEnv("CartPole-v1", categorical_action_encoding=True), RewardSum())
    env.set_seed(seed)
    return env


def mlp(n_in: int, hidden: int, n_out: int) -> nn.Module:
    return nn.Sequential(nn.Linear(n_in, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, n_out))


def make_actor(env, hidden: int) -> ProbabilisticActor:
    n_obs = env.observation_spec["observation"].shape[-1]
    n_actions = env.action_spec.space.n
    logits = TensorDictModule(mlp(n_obs, hidden, n_actions), in_keys=["observation"], out_keys=["logits"])
    return ProbabilisticActor(
        logits, in_keys=["logits"], distribution_class=Categorical, spec=env.action_spec, return_log_prob=True
    )


def make_critic(env, hidden: int) -> ValueOperator:
    n_obs = env.observation_spec["observation"].shape[-1]
    return ValueOperator(mlp(n_obs, hidden, 1), in_keys=["observation"])


def make_advantage(critic, gamma: float, lmbda: float) -> GAE:
    # Writes "advantage" and "value_target" into a rollout; the loss reuses both.
    return GAE(gamma=gamma, lmbda=lmbda, value_network=critic, average_gae=False)


def make_loss(actor, critic, eta: float, gate: str) -> DelightReinforceLoss:
    # normalize_advantage standardises each minibatch's advantage, as ClipPPOLoss does, before the gate.
    return DelightReinforceLoss(
        actor, critic, eta=eta, gate=gate, normalize_advantage=True, loss_critic_type="l2"
    )


def make_optimizer(actor, critic, lr: float) -> torch.optim.Adam:
    # One parameter group per network, so that the gradient clipping in update() scales each on its own:
    # clipped together, the critic's squared error (returns in the hundreds) would shrink the actor's steps.
    # The loss holds these same parameters (loss.parameters() lists both networks').
    return torch.optim.Adam([{"params": actor.parameters()}, {"params": critic.parameters()}], lr=lr)


def make_replay_buffer(frames_per_batch: int, minibatch_size: int, seed: int) -> ReplayBuffer:
    # Holds one rollout; drop_last with a sampler without replacement: frames_per_batch // minibatch_size
    # samples are one shuffled pass over it (an epoch). Its own generator keeps the order seeded.
    return ReplayBuffer(
        storage=LazyTensorStorage(frames_per_batch),
        sampler=SamplerWithoutReplacement(drop_last=True),
        batch_size=minibatch_size,
        generator=torch.Generator().manual_seed(seed),
    )


def make_collector(env, actor, frames_per_batch: int, total_frames: int) -> Collector:
    return Collector(
        env,
        actor,
        frames_per_batch=frames_per_batch,
        total_frames=total_frames,
        auto_register_policy_transforms=False,
    )


def update(loss, advantage, optimizer, replay_buffer, batch, epochs: int, critic_coef: float, max_grad_norm: float):
    """PPO's loop on one rollout: ``epochs`` passes of shuffled minibatches, GAE recomputed before each;
    returns the last minibatch's loss outputs, detached."""
    steps_per_epoch = batch.numel() // replay_buffer.batch_size
    out = None
    for _ in range(epochs):
        with torch.no_grad():
            advantage(batch)
        replay_buffer.extend(batch)  # overwrites the previous epoch's copy: the buffer holds one rollout
        for _ in range(steps_per_epoch):
            out = loss(replay_buffer.sample())
            optimizer.zero_grad(set_to_none=True)
            (out["loss_actor"] + critic_coef * out["loss_value"]).backward()
            for group in optimizer.param_groups:  # the actor's and the critic's, each clipped on its own
                torch.nn.utils.clip_grad_norm_(group["params"], max_grad_norm)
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
    advantage = make_advantage(critic, args.gamma, args.lmbda)
    loss = make_loss(actor, critic, args.eta, args.gate)
    optimizer = make_optimizer(actor, critic, args.lr)
    replay_buffer = make_replay_buffer(args.frames_per_batch, args.minibatch_size, args.seed)
    collector = make_collector(env, actor, args.frames_per_batch, args.frames)

    returns: list[float] = []
    frames, next_log = 0, args.log_every
    start = time.perf_counter()
    for batch in collector:
        stats = update(
            loss, advantage, optimizer, replay_buffer, batch, args.epochs, args.critic_coef, args.max_grad_norm
        )
        returns.extend(episode_returns(batch))
        frames += batch.numel()
        if frames >= next_log:
            recent = returns[-args.window :]
            mean = sum(recent) / len(recent) if recent else math.nan
            print(
                f"frames {frames:6d}  episodes {len(returns):4d}  mean return {mean:6.1f}  "
                f"gate_mean {stats['gate_mean'].item():.3f}  entropy {stats['entropy'].item():.3f}  "
                f"{time.perf_counter() - start:5.1f} s",
                flush=True,
            )
            next_log = (frames // args.log_every + 1) * args.log_every  # a batch may cross several
    collector.shutdown()

    recent = returns[-args.window :]
    final = sum(recent) / len(recent) if recent else math.nan
    print(
        f"final: mean return of the last {len(recent)} episodes {final:.1f} "
        f"({frames} frames, {len(returns)} episodes, {time.perf_counter() - start:.1f} s)"
    )
    return final


if __name__ == "__main__":
    main()

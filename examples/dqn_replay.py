"""Delightful DQN (double DQN with the delight gate) on CartPole-v1 in a plain TorchRL pipeline.

The pieces are TorchRL's own: a ``GymEnv`` with a ``RewardSum`` transform, a
``QValueActor`` followed by an ``EGreedyModule`` for acting, a ``Collector``, a
replay buffer (uniform, or prioritized with ``--prioritized``), a target-network
updater (``SoftUpdate`` or ``HardUpdate``), and ``DelightDQNLoss`` in place of
``DQNLoss``. The gate weights each squared TD error by ``sigmoid(|delta| * l / eta)``,
``l = -log softmax(Q(s, .))_a``.

    python examples/dqn_replay.py                              # the gated run (eta=1)
    python examples/dqn_replay.py --gate none                  # plain double DQN
    python examples/dqn_replay.py --prioritized --target soft  # prioritized replay, Polyak target
    python examples/dqn_replay.py --frames 2000                # a quick look
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("RL_WARNINGS", "False")

import torch
from tensordict.nn import TensorDictSequential
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictPrioritizedReplayBuffer, TensorDictReplayBuffer
from torchrl.envs import GymEnv, RewardSum, TransformedEnv
from torchrl.modules import EGreedyModule, QValueActor
from torchrl.objectives import HardUpdate, SoftUpdate

from torchrl_delight import DelightDQNLoss


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=20_000, help="training budget, in environment steps")
    parser.add_argument("--eta", type=float, default=1.0, help="gate temperature")
    parser.add_argument("--gate", choices=("sigmoid", "hard", "none"), default="sigmoid")
    parser.add_argument("--gamma", type=float, default=0.99)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--hidden", type=int, default=128)
    parser.add_argument("--frames-per-batch", type=int, default=16, help="environment steps per collector batch")
    parser.add_argument("--updates-per-batch", type=int, default=16, help="gradient steps per collector batch")
    parser.add_argument("--batch-size", type=int, default=64)
    parser.add_argument("--buffer-size", type=int, default=10_000)
    parser.add_argument("--random-frames", type=int, default=1_000, help="uniformly random steps before learning")
    parser.add_argument("--eps-start", type=float, default=1.0)
    parser.add_argument("--eps-end", type=float, default=0.02)
    parser.add_argument("--eps-frames", type=int, default=8_000, help="steps over which epsilon anneals")
    parser.add_argument("--prioritized", action="store_true", help="prioritized replay (priority: squared TD error)")
    parser.add_argument("--alpha", type=float, default=0.6, help="prioritized replay: priority exponent")
    parser.add_argument("--beta", type=float, default=0.4, help="prioritized replay: importance-weight exponent")
    parser.add_argument("--target", choices=("hard", "soft"), default="hard", help="target-network update")
    parser.add_argument("--target-interval", type=int, default=500, help="hard target: gradient steps between copies")
    parser.add_argument("--tau", type=float, default=0.005, help="soft target: Polyak step per gradient step")
    parser.add_argument("--log-every", type=int, default=2_000, help="print a line every this many steps")
    parser.add_argument("--window", type=int, default=50, help="episodes in the final mean return")
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    return parser.parse_args(argv)


def make_env(seed: int) -> TransformedEnv:
    # Integer actions, as QValueActor and DQNLoss's "categorical" action space expect;
    # RewardSum records each episode's return for logging.
    env = TransformedEnv(GymEnv("CartPole-v1", categorical_action_encoding=True), RewardSum())
    env.set_seed(seed)
    return env


def make_q_network(env, hidden: int) -> QValueActor:
    n_obs = env.observation_spec["observation"].shape[-1]
    n_actions = env.action_spec.space.n
    mlp = nn.Sequential(nn.Linear(n_obs, hidden), nn.ReLU(), nn.Linear(hidden, n_actions))
    return QValueActor(mlp, in_keys=["observation"], spec=env.action_spec)


def make_exploration(env, eps_start: float, eps_end: float, eps_frames: int) -> EGreedyModule:
    return EGreedyModule(env.action_spec, eps_init=eps_start, eps_end=eps_end, annealing_num_steps=eps_frames)


def make_loss(q_network, eta: float, gate: str, gamma: float) -> DelightDQNLoss:
    # double_dqn picks the next action with the online network and values it with the target
    # network, which delay_value keeps as a separate copy.
    loss = DelightDQNLoss(
        q_network, eta=eta, gate=gate, double_dqn=True, delay_value=True,
        action_space="categorical", loss_function="l2",
    )
    loss.make_value_estimator(gamma=gamma)
    return loss


def make_target_updater(loss, kind: str, interval: int, tau: float) -> HardUpdate | SoftUpdate:
    if kind == "hard":
        return HardUpdate(loss, value_network_update_interval=interval)
    return SoftUpdate(loss, tau=tau)


def make_replay_buffer(size: int, batch_size: int, prioritized: bool, alpha: float, beta: float, seed: int):
    storage = LazyTensorStorage(size)
    # Without a generator of its own the prioritized sampler draws from NumPy's global RNG,
    # which torch.manual_seed does not seed.
    generator = torch.Generator().manual_seed(seed)
    if prioritized:
        # The loss writes each sample's squared TD error under "td_error", the buffer's default priority key.
        return TensorDictPrioritizedReplayBuffer(
            alpha=alpha, beta=beta, storage=storage, batch_size=batch_size, generator=generator
        )
    return TensorDictReplayBuffer(storage=storage, batch_size=batch_size, generator=generator)


def make_collector(env, policy, frames_per_batch: int, total_frames: int, random_frames: int) -> Collector:
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=total_frames,
        init_random_frames=random_frames,
        auto_register_policy_transforms=False,
    )


def update(loss: DelightDQNLoss, optimizer, target_updater, replay_buffer, prioritized: bool):
    """One gradient step on a replay sample, then the target and priority updates; returns the outputs, detached."""
    sample = replay_buffer.sample()
    out = loss(sample)
    optimizer.zero_grad(set_to_none=True)
    out["loss"].backward()
    optimizer.step()
    target_updater.step()
    if prioritized:
        replay_buffer.update_tensordict_priority(sample)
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
    q_network = make_q_network(env, args.hidden)
    exploration = make_exploration(env, args.eps_start, args.eps_end, args.eps_frames)
    policy = TensorDictSequential(q_network, exploration)
    loss = make_loss(q_network, args.eta, args.gate, args.gamma)
    target_updater = make_target_updater(loss, args.target, args.target_interval, args.tau)
    # The target network's parameters are buffers of the loss, so loss.parameters() is the online network only.
    optimizer = torch.optim.Adam(loss.parameters(), lr=args.lr)
    replay_buffer = make_replay_buffer(
        args.buffer_size, args.batch_size, args.prioritized, args.alpha, args.beta, args.seed
    )
    collector = make_collector(env, policy, args.frames_per_batch, args.frames, args.random_frames)

    returns: list[float] = []
    frames, next_log, stats = 0, args.log_every, None
    start = time.perf_counter()
    for batch in collector:
        batch = batch.reshape(-1)
        replay_buffer.extend(batch)
        returns.extend(episode_returns(batch))
        frames += batch.numel()
        exploration.step(batch.numel())
        if frames >= args.random_frames:
            for _ in range(args.updates_per_batch):
                stats = update(loss, optimizer, target_updater, replay_buffer, args.prioritized)
        if frames >= next_log:
            recent = returns[-args.window :]
            mean = sum(recent) / len(recent) if recent else math.nan
            learning = "warming up" if stats is None else (
                f"gate_mean {stats['gate_mean'].item():.3f}  |td| {stats['td_error_abs_mean'].item():.3f}"
            )
            print(
                f"frames {frames:6d}  episodes {len(returns):4d}  mean return {mean:6.1f}  "
                f"eps {exploration.eps.item():.3f}  {learning}  {time.perf_counter() - start:5.1f} s",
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

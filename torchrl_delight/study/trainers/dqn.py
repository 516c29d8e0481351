"""DQN with or without the delight gate (the study's Delightful DQN and its vanilla twin),
for a population of runs trained side by side; a solo run is a population of one."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig

from torchrl_delight.study.collectors import EpsilonGreedy, FastTransitionRunner, TorchRLTransitionRunner
from torchrl_delight.study.envs import describe
from torchrl_delight.study.modules import make_q_network, q_module
from torchrl_delight.study.replay import make_buffer
from torchrl_delight.study.trainers.harness import Harness
from torchrl_delight.study.trainers.losses import make_dqn_loss
from torchrl_delight.study.trainers.optim import clear_grads

LOSS_COLUMNS = ["loss", "td_error_abs_mean", "epsilon", "updates"]


def epsilon_at(schedule: DictConfig, episode: int) -> float:
    """Per-episode exponential decay: ``max(end, start * decay ** episode)``."""
    return max(schedule.end, schedule.start * schedule.decay**episode)


def make_runner(cfgs: list[DictConfig], policy: EpsilonGreedy):
    first = cfgs[0]
    if first.collector == "torchrl":
        (cfg,) = cfgs  # solo runs only (checked with the config)
        return TorchRLTransitionRunner(cfg.env.id, policy, cfg.env.reward_shaping, cfg.seed)
    return FastTransitionRunner(first.env.id, first.env.reward_shaping, [cfg.seed for cfg in cfgs])


def make_replay(cfgs: list[DictConfig], task: dict):
    """Each member's own replay buffer (uniform, or prioritized with ``buffer.alpha`` and ``buffer.beta``)."""
    buffer = cfgs[0].buffer
    seeds = [cfg.seed for cfg in cfgs]
    return make_buffer(buffer.size, task["observation_size"], seeds, buffer.prioritized, buffer.alpha, buffer.beta)


def copy_target(loss, k: int) -> None:
    """Member k's hard target update: its slice of every target parameter becomes its online one."""
    online = loss.value_network_params.flatten_keys()
    target = loss.target_value_network_params.flatten_keys()
    with torch.no_grad():
        for key, value in online.items():
            target.get(key).data[k].copy_(value.data[k])


def gradient_step(loss, optimizer, batch, learning: list[bool]):
    """One gradient step for every learning member on its own ``batch[k]``; returns the loss's output."""
    out = loss(batch)
    per_member = out.get("loss")
    clear_grads(optimizer)
    (per_member.sum() if all(learning) else per_member[torch.tensor(learning)].sum()).backward()
    optimizer.step(learning)
    return out


class Learner:
    """One gradient step per env step for each member whose replay holds ``learning_starts`` transitions.

    All learning members step in one loss call on a ``[K, batch]`` batch; each
    member's loss is its own batch's, and a member that does not learn this step
    is left as it was. A member's loss is logged from each of its updates, its gate
    diagnostics from one update in ``diagnostics_every`` (the first of each of its
    episodes included), which is how often the loss computes them.
    """

    def __init__(self, loss, optimizer, replay, batch_size: int, learning_starts: int, diagnostics_every: int = 1):
        self.loss, self.optimizer, self.replay = loss, optimizer, replay
        self.batch_size, self.learning_starts = batch_size, learning_starts
        self.diagnostics_every = diagnostics_every
        members = replay.members
        self._losses: list[list[float]] = [[] for _ in range(members)]  # this episode's, per member
        self._diagnostic_sums: list[list[float] | None] = [None] * members
        self._diagnosed = [0] * members

    def reset_episode(self, k: int) -> None:
        self._losses[k], self._diagnostic_sums[k], self._diagnosed[k] = [], None, 0

    def step(self, stepped: list[bool]) -> None:
        learning = [s and self.replay.size(k) >= self.learning_starts for k, s in enumerate(stepped)]
        if not any(learning):
            return
        diagnosing = [on and len(self._losses[k]) % self.diagnostics_every == 0 for k, on in enumerate(learning)]
        if any(diagnosing) != self.loss.diagnostics:  # nn.Module's __setattr__ is slow enough to matter here
            self.loss.diagnostics = any(diagnosing)
        batch = self.replay.sample(self.batch_size, learning)
        out = gradient_step(self.loss, self.optimizer, batch, learning)
        self.replay.update_priority(batch)
        losses = out.get("loss").detach().tolist()
        if any(diagnosing):
            columns = torch.stack([out.get(key) for key in self.loss.diagnostic_keys], -1).tolist()  # [K][keys]
        for k, on in enumerate(learning):
            if not on:
                continue
            self._losses[k].append(losses[k])
            if diagnosing[k]:
                sums = self._diagnostic_sums[k]
                self._diagnostic_sums[k] = columns[k] if sums is None else [a + b for a, b in zip(sums, columns[k])]
                self._diagnosed[k] += 1

    def episode_means(self, k: int) -> dict:
        losses = self._losses[k]
        if not losses:
            return {"updates": 0}  # before learning starts: the loss columns stay empty (nan)
        means = [value / self._diagnosed[k] for value in self._diagnostic_sums[k]]
        return {"loss": sum(losses) / len(losses), **dict(zip(self.loss.diagnostic_keys, means)), "updates": len(losses)}


def train_dqn(cfgs: list[DictConfig], run_dirs: list[Path], tensorboards=None) -> list[dict]:
    harness = Harness(cfgs, run_dirs, tensorboards)  # threads and seeds first
    first, method, seeds = cfgs[0], cfgs[0].method, harness.seeds
    task = describe(first.env.id)
    q_network = make_q_network(task["observation_size"], task["n_actions"], first.env.hidden, seeds)
    loss = make_dqn_loss(cfgs, q_network)
    optimizer = harness.adam((loss.parameters(), first.env.lr_policy))
    replay = make_replay(cfgs, task)
    policy = EpsilonGreedy(q_module(q_network).acting_forward(), task["n_actions"], seeds)
    runner = make_runner(cfgs, policy)
    learner = Learner(loss, optimizer, replay, first.buffer.batch_size, method.learning_starts, method.diagnostics_every)
    tensors = [*loss.value_network_params.values(True, True), *loss.target_value_network_params.values(True, True)]
    books = harness.open(LOSS_COLUMNS, tensors, optimizer, runner=runner, replay=replay, policy=policy)
    for k, book in enumerate(books):
        policy.epsilon[k] = epsilon_at(method.epsilon, book.episode)

    for stepping in harness.iterations():  # one env step of every member whose run is not done
        ended = runner.step(policy, replay, stepping)
        learner.step(stepping)
        for k, (book, stats) in enumerate(zip(books, ended)):
            if stats is None:
                continue
            book.log_episode(stats, {**learner.episode_means(k), "epsilon": policy.epsilon[k]})
            learner.reset_episode(k)
            policy.epsilon[k] = epsilon_at(method.epsilon, book.episode)
            if book.episode % method.target_update_episodes == 0:
                copy_target(loss, k)
    return harness.finish(runner)


__all__ = ["train_dqn"]

"""DQN with or without the delight gate (the study's Delightful DQN and its vanilla twin)."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig
from torchrl.objectives import HardUpdate

from torchrl_delight.study.collectors import EpsilonGreedy, FastTransitionRunner, TorchRLTransitionRunner
from torchrl_delight.study.envs import describe
from torchrl_delight.study.modules import make_q_network, q_module
from torchrl_delight.study.replay import make_buffer
from torchrl_delight.study.trainers.losses import make_dqn_loss
from torchrl_delight.study.trainers.optim import clear_grads, make_adam
from torchrl_delight.study.trainers.runbook import RunBook, columns_for
from torchrl_delight.study.trainers.runtime import fewer_gc_pauses, seed_everything

LOSS_COLUMNS = ["loss", "td_error_abs_mean", "epsilon", "updates"]


def epsilon_at(schedule: DictConfig, episode: int) -> float:
    """Per-episode exponential decay: ``max(end, start * decay ** episode)``."""
    return max(schedule.end, schedule.start * schedule.decay**episode)


def make_runner(cfg: DictConfig, policy: EpsilonGreedy):
    if cfg.collector == "torchrl":
        return TorchRLTransitionRunner(cfg.env.id, policy, cfg.env.reward_shaping, cfg.seed)
    return FastTransitionRunner(cfg.env.id, cfg.env.reward_shaping, cfg.seed)


class Learner:
    """One gradient step per env step once the buffer holds ``learning_starts`` transitions.

    The loss is logged from every update; the gate diagnostics from one update in
    ``diagnostics_every`` (the first of each episode included), which is how often
    the loss computes them.
    """

    def __init__(self, loss, optimizer, buffer, batch_size: int, learning_starts: int, diagnostics_every: int = 1):
        self.loss, self.optimizer, self.buffer = loss, optimizer, buffer
        self.batch_size, self.learning_starts = batch_size, learning_starts
        self.diagnostics_every = diagnostics_every
        self.reset_episode()

    @property
    def updates(self) -> int:
        return len(self._losses)

    def reset_episode(self) -> None:
        self._losses, self._diagnostic_sums, self._diagnosed = [], None, 0

    def step(self) -> None:
        if len(self.buffer) < self.learning_starts:
            return
        batch = self.buffer.sample(self.batch_size)
        diagnose = self.updates % self.diagnostics_every == 0
        if diagnose != self.loss.diagnostics:  # nn.Module's __setattr__ is slow enough to matter here
            self.loss.diagnostics = diagnose
        out = self.loss(batch)
        loss = out.get("loss")
        clear_grads(self.optimizer)
        loss.backward()
        self.optimizer.step()
        self.buffer.update_priority(batch)
        self._losses.append(loss.detach())
        if diagnose:
            values = torch.stack([out.get(key) for key in self.loss.diagnostic_keys])  # one stack: all scalars
            self._diagnostic_sums = values if self._diagnostic_sums is None else self._diagnostic_sums + values
            self._diagnosed += 1

    def episode_means(self) -> dict:
        if not self.updates:
            return {"updates": 0}  # before learning starts: the loss columns stay empty (nan)
        means = (self._diagnostic_sums / self._diagnosed).tolist()
        return {
            "loss": torch.stack(self._losses).mean().item(),
            **dict(zip(self.loss.diagnostic_keys, means)),
            "updates": self.updates,
        }


def train_dqn(cfg: DictConfig, run_dir: Path, tensorboard=None) -> dict:
    seed_everything(cfg.seed, cfg.threads)
    task = describe(cfg.env.id)
    method = cfg.method
    q_network = make_q_network(task["observation_size"], task["n_actions"], cfg.env.hidden)
    loss = make_dqn_loss(cfg, q_network)
    optimizer = make_adam([(loss.parameters(), cfg.env.lr_policy)], fused=cfg.optim.fused)
    copy_target = HardUpdate(loss, value_network_update_interval=0)  # interval 0: copies on every step() call
    buffer = make_buffer(
        cfg.buffer.size, task["observation_size"], cfg.buffer.prioritized, cfg.buffer.alpha, cfg.buffer.beta
    )
    policy = EpsilonGreedy(q_module(q_network), task["n_actions"])
    runner = make_runner(cfg, policy)
    learner = Learner(
        loss, optimizer, buffer, cfg.buffer.batch_size, method.learning_starts, method.diagnostics_every
    )
    parts = {"loss": loss, "optimizer": optimizer, "buffer": buffer, "runner": runner}
    book = RunBook(cfg, run_dir, columns_for(LOSS_COLUMNS), parts)
    book.open(tensorboard)  # restores the parts from the checkpoint when resuming

    with fewer_gc_pauses():
        while not book.done:
            policy.epsilon = epsilon_at(method.epsilon, book.episode)
            learner.reset_episode()
            stats = runner.run_episode(policy, buffer, learner.step)
            previous = book.episode
            book.log_episode(stats, {**learner.episode_means(), "epsilon": policy.epsilon})
            if book.episode % method.target_update_episodes == 0:
                copy_target.step()
            book.save_if_due(previous)
    runner.close()
    return book.finish()

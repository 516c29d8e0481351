"""Pieces both training loops share: seeding, optimizer, losses, checkpoints, run bookkeeping."""

from __future__ import annotations

import contextlib
import gc
import random
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torchrl.objectives import ValueEstimators

from torchrl_delight.dqn import DelightDQNLoss
from torchrl_delight.optim import LeanAdam
from torchrl_delight.reinforce import DelightReinforceLoss
from torchrl_delight.runlog import BASE_COLUMNS, CHECKPOINT_FILE, MetricsLog, Progress, atomic_write_bytes, write_summary


def seed_everything(seed: int, threads: int) -> None:
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)


def rng_state() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}


def set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])


def save_checkpoint(run_dir: Path, state: dict) -> None:
    atomic_write_bytes(Path(run_dir) / CHECKPOINT_FILE, lambda handle: torch.save(state, handle))


def load_checkpoint(run_dir: Path) -> dict | None:
    path = Path(run_dir) / CHECKPOINT_FILE
    if not path.exists():
        return None
    return torch.load(path, weights_only=False)


def make_adam(groups: list[tuple[list, float]], fused: bool) -> torch.optim.Adam:
    """Adam over ``(parameters, learning rate)`` groups; fused: :class:`LeanAdam`, else torch's default."""
    param_groups = [{"params": list(p), "lr": lr} for p, lr in groups]
    # Fused: one kernel per step for all tensors, called without torch.optim's per-step overhead.
    return LeanAdam(param_groups) if fused else torch.optim.Adam(param_groups)


@contextlib.contextmanager
def fewer_gc_pauses(gen0_threshold: int = 50_000):
    """Run the training loop with rarer cyclic-garbage collections.

    Every update allocates many short-lived Python objects (TensorDicts, tensors), so
    the default threshold (700 allocations) collects every few env steps; this cost
    the DQN pipeline ~10% of its time here. Objects that exist before the loop (the
    modules, the buffer) are frozen out of collection; settings are restored after.
    """
    old = gc.get_threshold()
    gc.freeze()
    gc.set_threshold(gen0_threshold, *old[1:])
    try:
        yield
    finally:
        gc.set_threshold(*old)
        gc.unfreeze()


def clear_grads(optimizer: torch.optim.Optimizer) -> None:
    """``optimizer.zero_grad()`` (set to None) without its per-call overhead (~30 us here)."""
    for group in optimizer.param_groups:
        for param in group["params"]:
            param.grad = None


def make_pg_loss(cfg: DictConfig, actor, critic) -> DelightReinforceLoss:
    method = cfg.method
    loss = DelightReinforceLoss(
        actor,
        critic,
        eta=cfg.eta,
        gate=method.gate,
        threshold=method.threshold,
        surprisal_clip=method.surprisal_clip,
        normalize_advantage=method.normalize_advantage,
        loss_critic_type=method.loss_critic_type,
    )
    # TD(1) on whole episodes: Monte-Carlo returns minus the value baseline (the study's setting).
    loss.make_value_estimator(ValueEstimators.TD1, gamma=cfg.env.gamma)
    return loss


def make_dqn_loss(cfg: DictConfig, q_network) -> DelightDQNLoss:
    method = cfg.method
    loss = DelightDQNLoss(
        q_network,
        eta=cfg.eta,
        gate=method.gate,
        threshold=method.threshold,
        double_dqn=method.double_dqn,
        delay_value=True,
        loss_function=method.loss_function,
        action_space="categorical",
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.env.gamma)
    loss.loss_mask_key = None  # replay batches are single transitions: nothing is padded
    return loss


@dataclass
class RunBook:
    """Counters, metrics, checkpoints and the summary of one run directory.

    ``parts`` are the objects a checkpoint holds (anything with ``state_dict`` and
    ``load_state_dict``: loss, optimizer, collector, buffer), saved and restored by name.
    """

    cfg: DictConfig
    run_dir: Path
    columns: list[str]
    parts: dict
    episode: int = 0
    env_steps: int = 0
    wall_seconds: float = 0.0
    _started: float = field(default_factory=time.perf_counter)

    def open(self, tensorboard=None) -> None:
        """Start the metrics (and, with ``cfg.resume``, restore the checkpoint first)."""
        restored = load_checkpoint(self.run_dir) if self.cfg.resume else None
        if restored is not None:
            for name, part in self.parts.items():
                part.load_state_dict(restored[name])
            self.episode, self.env_steps = restored["episode"], restored["env_steps"]
            self.wall_seconds = restored["wall_seconds"]
            set_rng_state(restored["rng"])
        self.metrics = MetricsLog(
            self.run_dir, self.columns, resume_from_episode=self.episode if restored else None, tensorboard=tensorboard
        )
        self.progress = Progress(
            self.total_episodes, initial=self.episode, enabled=self.cfg.progress,
            label=f"{self.cfg.env.name}/{self.cfg.method.name}",
        )
        self._started = time.perf_counter()

    @property
    def total_episodes(self) -> int:
        return int(self.cfg.episodes if self.cfg.episodes is not None else self.cfg.env.episodes)

    @property
    def done(self) -> bool:
        return self.episode >= self.total_episodes

    def elapsed(self) -> float:
        return self.wall_seconds + time.perf_counter() - self._started

    def log_episode(self, stats, diagnostics: dict) -> None:
        self.episode += 1
        self.env_steps += stats.length
        row = self.metrics.log(
            {
                "episode": self.episode,
                "env_steps": self.env_steps,
                "return": stats.true_return,
                "shaped_return": stats.shaped_return,
                "length": stats.length,
                **diagnostics,
                "wall_seconds": self.elapsed(),
            }
        )
        self.progress.update(row, stats.length)

    def checkpoint_due(self, previous_episode: int) -> bool:
        every = self.cfg.checkpoint_every
        return bool(every) and (self.episode // every > previous_episode // every or self.done)

    def save_if_due(self, previous_episode: int) -> None:
        if not self.checkpoint_due(previous_episode):
            return
        save_checkpoint(
            self.run_dir,
            {
                "episode": self.episode,
                "env_steps": self.env_steps,
                "wall_seconds": self.elapsed(),
                "rng": rng_state(),
                **{name: part.state_dict() for name, part in self.parts.items()},
            },
        )

    def finish(self) -> dict:
        self.metrics.close()
        self.progress.close()
        summary = {
            "env": self.cfg.env.name,
            "env_id": self.cfg.env.id,
            "method": self.cfg.method.name,
            "eta": float(self.cfg.eta),
            "seed": int(self.cfg.seed),
            "episodes": self.episode,
            "env_steps": self.env_steps,
            "wall_seconds": self.elapsed(),
            "final_mean50_return": self.metrics.mean50_return,
            "final_mean50_length": self.metrics.mean50_length,
            "config": OmegaConf.to_container(self.cfg, resolve=True),
        }
        write_summary(self.run_dir, summary)
        return summary


def columns_for(extra: list[str]) -> list[str]:
    return [*BASE_COLUMNS, *extra, "wall_seconds"]

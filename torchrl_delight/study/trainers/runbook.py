"""A run directory's bookkeeping: counters, metrics, checkpoints and the summary."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from torchrl_delight.study.config import ConfigError, budget
from torchrl_delight.study.runlog import (
    BASE_COLUMNS, CHECKPOINT_FILE, MetricsLog, Progress, compact_record, read_metrics, unreadable_checkpoint, write_summary,
)
from torchrl_delight.study.trainers.checkpoints import load_checkpoint, rng_state, save_checkpoint, set_rng_state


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
    _finished_after: float | None = None

    def open(self, tensorboard=None, progress: bool = True) -> None:
        """Start the metrics (and, with ``cfg.resume``, restore the checkpoint first)."""
        restored = load_checkpoint(self.run_dir) if self.cfg.resume else None
        if restored is not None:
            missing = [name for name in self.parts if name not in restored]
            if missing:  # e.g. a policy-gradient checkpoint written before runs were populations
                reason = f"it holds no {', '.join(missing)} state: written by another version of train.py"
                raise ConfigError(unreadable_checkpoint(self.run_dir / CHECKPOINT_FILE, reason))
            for name, part in self.parts.items():
                try:
                    part.load_state_dict(restored[name])
                except ValueError as error:  # a part's own check of what it is given
                    raise ConfigError(unreadable_checkpoint(self.run_dir / CHECKPOINT_FILE, error)) from None
            self.episode, self.env_steps = restored["episode"], restored["env_steps"]
            self.wall_seconds = restored["wall_seconds"]
            set_rng_state(restored["rng"])
        self.metrics = MetricsLog(
            self.run_dir, self.columns, resume_from_episode=self.episode if restored else None, tensorboard=tensorboard
        )
        self.progress = Progress(
            self.total_episodes, initial=self.episode, enabled=self.cfg.progress and progress,
            label=f"{self.cfg.env.name}/{self.cfg.method.name}",
        )
        self._started = time.perf_counter()

    def __post_init__(self) -> None:
        # Read once: a population's loop asks every member whether it is done on every step.
        self.total_episodes, self.total_env_steps = budget(self.cfg)

    @property
    def done(self) -> bool:
        """The episode budget or the step budget is reached (whichever the run has, the first)."""
        return (self.total_episodes is not None and self.episode >= self.total_episodes) or (
            self.total_env_steps is not None and self.env_steps >= self.total_env_steps
        )

    def episodes_left(self) -> float:
        """Episodes the episode budget still allows (infinite under a step budget alone; 0 once done)."""
        if self.done:
            return 0
        return float("inf") if self.total_episodes is None else self.total_episodes - self.episode

    def elapsed(self) -> float:
        """Seconds the run has trained; a finished one stops counting (its population may go on)."""
        if self._finished_after is not None:
            return self._finished_after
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
        if self.done:
            self._finished_after = self.elapsed()
        self.progress.update(row, stats.length)

    def checkpoint_due(self, previous_episode: int) -> bool:
        """A checkpoint boundary was crossed, or the run just finished (a finished run
        waiting for its population's other members is not saved again)."""
        every = self.cfg.checkpoint_every
        if not every or self.episode == previous_episode:
            return False
        return self.episode // every > previous_episode // every or self.done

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
                # What the run computes, as JSON (a plain string): a resume compares it with its own
                # config, and the command-line check reads it without torch (runlog.checkpoint_meta).
                "config": json.dumps(OmegaConf.to_container(self.cfg, resolve=True)),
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
            # The learning curve and late diagnostics, compact (runlog.compact_record): the report reads
            # them where only the summaries are kept. From metrics.csv, read back: it holds every episode
            # of the run, those before a resume included (flushed row by row, truncated to the checkpoint's).
            **compact_record(read_metrics(self.metrics.path)),
        }
        write_summary(self.run_dir, summary)
        return summary


def columns_for(extra: list[str]) -> list[str]:
    """A run's metrics columns: the base ones, then ``extra``'s others, then ``wall_seconds``."""
    return [*BASE_COLUMNS, *(column for column in extra if column not in BASE_COLUMNS), "wall_seconds"]

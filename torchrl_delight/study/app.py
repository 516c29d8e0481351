"""What ``train.py`` does once Hydra has composed the config of one run."""

from __future__ import annotations

import sys
from pathlib import Path

from omegaconf import DictConfig, open_dict

from torchrl_delight.study.config import ConfigError, check_run_dir, validate
from torchrl_delight.study.runlog import read_summary

# What a run returns to Hydra (an objective-based sweeper maximises it): the final
# mean50 return, higher is better on every task (Acrobot's and MountainCar's returns
# are minus their episode lengths).
OBJECTIVE = "final_mean50_return"


def make_tensorboard(cfg: DictConfig, run_dir: Path):
    if cfg.logger != "tensorboard":
        return None
    from torchrl.record.loggers import TensorboardLogger

    return TensorboardLogger(exp_name="tensorboard", log_dir=str(run_dir))


def run(cfg: DictConfig, run_dir: Path) -> dict:
    """Train one agent in ``run_dir``; returns its summary."""
    validate(cfg)
    action = check_run_dir(run_dir, cfg.resume)
    if action == "skip":
        print(f"already finished: {run_dir}", flush=True)
        return read_summary(run_dir)
    with open_dict(cfg):
        cfg.resume = action == "resume"
    if cfg.method.family == "pg":
        from torchrl_delight.study.trainers.pg import train_pg as train
    else:
        from torchrl_delight.study.trainers.dqn import train_dqn as train
    summary = train(cfg, run_dir, tensorboard=make_tensorboard(cfg, run_dir))
    print(
        f"{summary['env']}/{summary['method']} eta={summary['eta']} seed={summary['seed']}: "
        f"mean50_return={summary['final_mean50_return']:.2f} mean50_length={summary['final_mean50_length']:.1f} "
        f"in {summary['wall_seconds']:.1f}s; results in {run_dir}",
        flush=True,
    )
    return summary


def fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr, flush=True)
    raise SystemExit(2)


__all__ = ["OBJECTIVE", "ConfigError", "fail", "run"]

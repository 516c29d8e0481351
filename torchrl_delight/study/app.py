"""What ``train.py`` does once Hydra has composed the config of one run."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

from omegaconf import DictConfig, open_dict

from torchrl_delight.study.config import ConfigError, validate
from torchrl_delight.study.rundir import check_run_dir, explicit_keys
from torchrl_delight.study.runlog import claim_run_dir, read_summary, release_run_dir

# What a run returns to Hydra (an objective-based sweeper maximises it): the final
# mean50 return, higher is better on every task (Acrobot's and MountainCar's returns
# are minus their episode lengths).
OBJECTIVE = "final_mean50_return"


def make_tensorboard(cfg: DictConfig, run_dir: Path):
    if cfg.logger != "tensorboard":
        return None
    from torchrl.record.loggers import TensorboardLogger

    return TensorboardLogger(exp_name="tensorboard", log_dir=str(run_dir))


def run_job(cfg: DictConfig, output_dir: Path, overrides=None) -> float | None:
    """What one Hydra job does: train its run in ``output_dir`` and return its objective, or,
    for a population sweep's job, train its group of runs (each in its own directory).
    ``overrides``: the job's command-line overrides (``hydra.overrides.task``), what a finished
    run in ``output_dir`` is compared with (:func:`~torchrl_delight.study.rundir.check_run_dir`)."""
    if cfg.population.group is None:
        return run(cfg, output_dir, overrides)[OBJECTIVE]
    from torchrl_delight.study.population import group_members

    run_population(*group_members(cfg))
    return None


def run(cfg: DictConfig, run_dir: Path, overrides=None) -> dict:
    """Train one agent in ``run_dir``; returns its summary."""
    return run_population([cfg], [run_dir], None if overrides is None else [overrides])[0]


def run_population(cfgs: list[DictConfig], run_dirs: list[Path], overrides=None) -> list[dict]:
    """Train the runs of ``cfgs`` side by side in one process, each in its own directory.

    The runs must share a process (the population sweeper groups only such runs) and
    are trained as one population. Each is checked first: a finished run is skipped (``resume=auto``), a
    refused one is reported after the others have trained. ``overrides``: each run's command-line
    overrides, the keys a finished run must agree with to be skipped (None: every key). Returns the
    summaries of the runs that were not refused, in order.
    """
    actions, refused, seen = {}, [], {}
    for i, (cfg, run_dir) in enumerate(zip(cfgs, run_dirs)):
        key = str(Path(run_dir).resolve())
        if key in seen:  # the command-line check refuses such sweeps; never two runs in one directory
            refused.append(f"{run_dir} is the run directory of two runs of this group (runs {seen[key]} and {i}); neither trained there twice")
            actions.pop(seen[key], None)
            continue
        seen[key] = i
        try:
            validate(cfg)
            explicit = None if overrides is None or overrides[i] is None else explicit_keys(overrides[i])
            actions[i] = check_run_dir(run_dir, cfg.resume, cfg, explicit)
        except ConfigError as error:
            refused.append(str(error))
    summaries = {}
    for i, action in actions.items():
        if action == "skip":
            print(f"already finished: {run_dirs[i]}", flush=True)
            summaries[i] = read_summary(run_dirs[i])
    todo = []
    for i, action in actions.items():
        if action == "skip":
            continue
        Path(run_dirs[i]).mkdir(parents=True, exist_ok=True)  # a population member's, which Hydra does not make
        held = claim_run_dir(run_dirs[i])
        if held is None:
            todo.append(i)
        else:
            refused.append(held)
    try:
        _train_todo(cfgs, run_dirs, actions, todo, summaries)
    finally:
        for i in todo:
            release_run_dir(run_dirs[i])
    if refused:
        raise ConfigError("; ".join(refused))
    return [summaries[i] for i in sorted(summaries)]


def _train_todo(cfgs, run_dirs, actions, todo, summaries) -> None:
    for i in todo:
        with open_dict(cfgs[i]):
            cfgs[i].resume = actions[i] == "resume"
    if todo:
        from torchrl_delight.study.trainers.runtime import (
            absent_modules_recorded,
            deferred_torch_dynamo,
            return_large_blocks_to_the_os,
        )

        return_large_blocks_to_the_os()
        members = [cfgs[i] for i in todo]
        dirs = [run_dirs[i] for i in todo]
        with deferred_torch_dynamo():  # the trainers import TensorDict and TorchRL; nothing here compiles
            boards = [make_tensorboard(cfg, run_dir) for cfg, run_dir in zip(members, dirs)]
            train = _trainer(members[0].method.family)
        with absent_modules_recorded():  # TensorDict's probe for pandas, on every module output
            trained = train(members, dirs, boards)
        for i, summary in zip(todo, trained):
            summaries[i] = summary
            _report(summary, run_dirs[i])


# Each method family's training loop, ``train(cfgs, run_dirs, tensorboards) -> summaries``:
# its module under study/trainers/ and its name there (imported when a run needs it).
TRAINERS = {"pg": ("pg", "train_pg"), "dqn": ("dqn", "train_dqn"), "ppo": ("ppo", "train_ppo"),
            "ppo_pg": ("ppo", "train_ppo_pg"), "actor_learner": ("actor_learner", "train_actor_learner")}


def _trainer(family: str):
    """The training loop of a method family (one of :data:`TRAINERS`)."""
    module, name = TRAINERS[family]
    return getattr(importlib.import_module(f"torchrl_delight.study.trainers.{module}"), name)


def _report(summary: dict, run_dir: Path) -> None:
    print(
        f"{summary['env']}/{summary['method']} eta={summary['eta']} seed={summary['seed']}: "
        f"mean50_return={summary['final_mean50_return']:.2f} mean50_length={summary['final_mean50_length']:.1f} "
        f"in {summary['wall_seconds']:.1f}s; results in {run_dir}",
        flush=True,
    )


def fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr, flush=True)
    raise SystemExit(2)


__all__ = ["OBJECTIVE", "ConfigError", "fail", "run", "run_job", "run_population"]

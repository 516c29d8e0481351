"""``python -m torchrl_delight.study.reversal_answers RUN_DIR [...]``: what trained token-reversal runs answer.

For each actor-learner run on ``env=reverse`` (its checkpoint: the learner's last weights), the greedy answers to the
evaluation prompts: their exact-match error, the tokens right before the first error, and the share of each token in
the answers against the reversals'. A policy pushed away from a token (the landmine's, all zeros) writes it less often
than the reversals hold it. One markdown row a run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from torchrl_delight.study.config import ConfigError


def check_reversal(run_dir: Path, cfg) -> None:
    """Refuses, in one line, a run that did not train on token reversal."""
    if cfg.env.id != "reverse":
        raise ConfigError(f"{run_dir} trained on env.id={cfg.env.id!r}: name a token-reversal run (env=reverse)")


def answers_row(run_dir: Path) -> str:
    import torch

    from torchrl_delight.study.envs.reversal import answer_statistics
    from torchrl_delight.study.trainers.actor_learner import trained_task

    torch.set_num_threads(1)
    cfg, task = trained_task(run_dir, check=lambda cfg: check_reversal(run_dir, cfg))
    stats = answer_statistics(task.policy.model, int(cfg.env.length), int(cfg.env.vocab))
    shares = lambda values: ", ".join(f"{v:.3f}" for v in values)  # noqa: E731
    return (f"| {run_dir} | {100 * stats['greedy_error']:.1f} | {stats['right_prefix']:.2f} | {shares(stats['token_share'])} | "
            f"{shares(stats['reversal_share'])} |")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_delight.study.reversal_answers", description=__doc__.split("\n\n")[1])
    parser.add_argument("run_dirs", nargs="+", type=Path, help="actor-learner run directories on env=reverse")
    args = parser.parse_args(argv)
    missing = [str(d) for d in args.run_dirs if not d.is_dir()]
    if missing:
        sys.exit(f"error: not a run directory: {missing[0]}")
    from torchrl_delight.study.trainers.actor_learner import trained_config

    try:
        for run_dir in args.run_dirs:  # every run checked before the first is evaluated
            check_reversal(run_dir, trained_config(run_dir))
        print("| run | greedy error (%) | tokens right before the first error | token shares (0, 1, ...) | the reversals' |")
        print("|---|---|---|---|---|")
        for run_dir in args.run_dirs:
            print(answers_row(run_dir), flush=True)
    except ConfigError as error:
        sys.exit(f"error: {error}")


if __name__ == "__main__":
    main()

"""What trained token-reversal runs answer: python -m torchrl_delight.study.reversal_answers."""

import pytest
import torch

from training import summary, train_in_process

from torchrl_delight.study.config import ConfigError
from torchrl_delight.study.envs import describe_env
from torchrl_delight.study.envs.reversal import answer_statistics
from torchrl_delight.study.reversal_answers import answers_row, main
from torchrl_delight.study.trainers.actor_learner import make_task, task_parameters, trained_task


class Constant:
    """A reversal "model" whose greedy answer is always the same: [0, 1, 1, ...]."""

    def sample(self, prompt, greedy):
        answer = torch.ones_like(prompt)
        answer[:, 0] = 0
        return answer, None


def test_answer_statistics_count_the_answers_tokens_and_right_prefix():
    stats = answer_statistics(Constant(), 3, 2)  # all 8 prompts of H = 3, M = 2
    assert stats["greedy_error"] == pytest.approx(7 / 8)  # the reversal [0, 1, 1] is the one exact match
    # right before the first error: 0 tokens for the reversals 1xx, 1 for 00x, 2 for 010, 3 for 011
    assert stats["right_prefix"] == pytest.approx((2 * 1 + 1 * 2 + 1 * 3) / 8)
    assert stats["token_share"] == pytest.approx([1 / 3, 2 / 3]) and stats["reversal_share"] == pytest.approx([0.5, 0.5])


def test_a_trained_runs_answers_have_its_final_error(tmp_path, capsys):
    run_dir = tmp_path / "run"
    train_in_process(run_dir, "env=reverse", "env.length=4", "method=async_dg", "updates=10", "actors.landmines=0.2",
                     "env.kappa=1", "checkpoint_every=5")
    cfg, task = trained_task(run_dir)
    assert cfg.actors.landmines == 0.2
    fresh = make_task(cfg, describe_env(cfg.env))  # the run's initial weights
    assert any(not torch.equal(a, b) for a, b in zip(task_parameters(task), task_parameters(fresh), strict=True))
    main([str(run_dir)])
    row = capsys.readouterr().out.strip().splitlines()[-1].split(" | ")
    assert float(row[1]) == pytest.approx(100 * summary(run_dir)["final"]["greedy_error"], abs=0.05)
    assert sum(float(v) for v in row[3].split(", ")) == pytest.approx(1.0, abs=1e-3)


def test_a_run_without_a_checkpoint_or_off_reversal_is_refused_in_one_line(tmp_path):
    with pytest.raises(ConfigError, match="has no checkpoint.pt"):
        answers_row(tmp_path)
    train_in_process(tmp_path / "digits", "env=digits", "method=async_pg", "updates=3", "checkpoint_every=1")
    with pytest.raises(ConfigError, match=r"trained on env.id='digits': name a token-reversal run"):
        answers_row(tmp_path / "digits")


def test_a_bad_run_among_several_is_refused_before_any_is_evaluated(tmp_path, capsys):
    train_in_process(tmp_path / "reverse", "env=reverse", "env.length=3", "method=async_pg", "updates=2", "checkpoint_every=1")
    capsys.readouterr()
    with pytest.raises(SystemExit, match="has no checkpoint.pt"):
        main([str(tmp_path / "reverse"), str(tmp_path)])
    assert capsys.readouterr().out == ""  # no header, no row of the good run

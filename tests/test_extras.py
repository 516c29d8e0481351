"""Optional parts: a missing extra is one line naming the install command, before anything is written;
an objective-based sweeper (Optuna) tunes eta end to end."""

import pytest
import yaml

from torchrl_delight.study.app import OBJECTIVE
from torchrl_delight.study.cli import check_command_line
from torchrl_delight.study.config import ConfigError
from training import CONFIG_DIR, refused_in_process, summary, train_command

MISSING = [
    (["logger=tensorboard"], "tensorboard", 'logger=tensorboard needs the tensorboard extra, which is not installed: pip install -e ".[tensorboard]"'),
    (["-m", "hydra/launcher=cluster", "seed=0,1"], "hydra_plugins.hydra_submitit_launcher",
     'hydra/launcher=cluster needs the slurm extra, which is not installed: pip install -e ".[slurm]"'),
    (["-m", "hydra/sweeper=optuna", "eta=interval(0.1,10)"], "hydra_plugins.hydra_optuna_sweeper",
     'hydra/sweeper=optuna needs the optuna extra, which is not installed: pip install -e ".[optuna]"'),
    (["env=pendulum", "env.id=InvertedPendulum-v5"], "mujoco",
     'env.id=\'InvertedPendulum-v5\' needs the mujoco extra, which is not installed: pip install -e ".[mujoco]"'),
]


@pytest.mark.parametrize("argv, module, message", MISSING)
def test_a_missing_extra_is_one_line_with_the_install_command_and_nothing_is_written(tmp_path, monkeypatch, argv, module, message):
    # train.py's refusal, run in this process with ``module`` made unimportable, from tmp_path.
    run_dir = tmp_path / "run"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(__import__("sys").modules, module, None)  # a None entry: `import module` fails, find_spec finds none
    code, stdout, stderr = refused_in_process(*argv, f"hydra.run.dir={run_dir}", f"hydra.sweep.dir={run_dir}", "episodes=3")
    assert code == 2, stderr
    assert stderr.strip() == f"error: {message}"
    assert stdout == "" and list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("argv, module, message", [MISSING[0], MISSING[1]])
def test_train_py_names_a_missing_extra_in_one_line_on_stderr_and_writes_nothing(tmp_path, argv, module, message):
    run_dir = tmp_path / "run"
    result = train_command(*argv, f"hydra.run.dir={run_dir}", f"hydra.sweep.dir={run_dir}", "episodes=3", cwd=tmp_path, missing=[module])
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == f"error: {message}"
    assert result.stdout == "" and list(tmp_path.iterdir()) == []


def test_the_per_run_check_also_refuses_tensorboard_when_it_is_missing(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "tensorboard", None)
    with pytest.raises(ConfigError, match=r'pip install -e "\.\[tensorboard\]"'):
        check_command_line(["logger=tensorboard", "hydra.run.dir=/nonexistent/x"], CONFIG_DIR)


def test_the_up_front_check_tries_an_intervals_bounds_and_every_choice():
    # 2 bounds x 3 seeds; each combination composed and validated.
    assert check_command_line(["-m", "hydra/sweeper=optuna", "eta=interval(0.1,10)", "seed=0,1,2"], CONFIG_DIR) == 6
    with pytest.raises(ConfigError, match="eta=0 is not allowed: must be a finite positive number"):
        check_command_line(["-m", "hydra/sweeper=optuna", "eta=interval(0,10)"], CONFIG_DIR)
    with pytest.raises(ConfigError, match="env.hidden=-1 is not allowed"):
        check_command_line(["-m", "hydra/sweeper=optuna", "eta=interval(0.1,10)", "env.hidden=choice(64,-1)"], CONFIG_DIR)


@pytest.mark.slow
def test_a_three_trial_optuna_sweep_over_eta_runs_and_reports_the_best_eta(tmp_path):
    sweep_dir = tmp_path / "sweep"
    result = train_command(
        "-m", "hydra/sweeper=optuna", "hydra.sweeper.n_trials=3", "hydra.sweeper.direction=maximize",
        "hydra.sweeper.sampler.seed=0", "eta=interval(0.1,10)", "episodes=10", f"hydra.sweep.dir={sweep_dir}",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    best = yaml.safe_load((sweep_dir / "optimization_results.yaml").read_text())
    trials = [summary(path.parent) for path in sweep_dir.rglob("summary.json")]
    assert len(trials) == 3 and len({t["eta"] for t in trials}) == 3
    assert all(0.1 <= t["eta"] <= 10 for t in trials)
    best_trial = max(trials, key=lambda t: t[OBJECTIVE])
    assert best["best_value"] == pytest.approx(best_trial[OBJECTIVE])
    assert best["best_params"]["eta"] in {t["eta"] for t in trials}

"""May this run write here? A run directory checked against the run a command asks for
(``torchrl_delight.study.rundir``), finished runs included (issue 39)."""

import json

import pytest

from tests.training import CONFIG_DIR, ROOT, compose_config, refusal, snapshot, train_command, train_in_process
from torchrl_delight.study.cli import check
from torchrl_delight.study.config import ConfigError
from torchrl_delight.study.rundir import check_run_dir, explicit_keys


@pytest.mark.parametrize("resume", ["true", "auto"])
def test_a_finished_run_met_with_another_value_is_refused_naming_the_key_and_both_values(finished, resume):
    before = snapshot(finished)
    assert refusal("episodes=3", "eta=0.5", f"resume={resume}", f"hydra.run.dir={finished}") == (
        f"eta=0.5 is not allowed with resume: {finished} was trained with eta=1.0; "
        "rerun with eta=1.0, or choose another run directory"
    )
    # A group's choice is compared by its name; a smaller budget than the run's is still another config.
    assert refusal("episodes=3", "method=reinforce", f"resume={resume}", f"hydra.run.dir={finished}").startswith(
        f"method.name=reinforce is not allowed with resume: {finished} was trained with method.name=dpg;"
    )
    assert refusal("episodes=2", "env.hidden=64", f"resume={resume}", f"hydra.run.dir={finished}").startswith(
        "env.hidden=64 is not allowed with resume:"
    )
    assert snapshot(finished) == before


def test_a_finished_run_is_skipped_where_the_command_agrees(finished):
    for argv in (["episodes=3", "eta=1"], ["episodes=2", "method=dpg", "env=cartpole"], ["episodes=3", "progress=false", "threads=2"]):
        assert check([*argv, "resume=auto", f"hydra.run.dir={finished}"], CONFIG_DIR).action == "skip"


def test_a_finished_run_is_compared_only_in_the_keys_the_command_line_sets(tmp_path):
    # As a run trained before a default changed: its summary records the old default.
    train_in_process(tmp_path, "episodes=3", "checkpoint_every=0")
    path = tmp_path / "summary.json"
    old = json.loads(path.read_text())
    old["config"]["env"]["hidden"] = 64
    path.write_text(json.dumps(old))
    assert check(["episodes=3", "eta=1.0", "resume=auto", f"hydra.run.dir={tmp_path}"], CONFIG_DIR).action == "skip"
    assert refusal("episodes=3", "env.hidden=128", "resume=auto", f"hydra.run.dir={tmp_path}").startswith(
        f"env.hidden=128 is not allowed with resume: {tmp_path} was trained with env.hidden=64;"
    )
    cfg = compose_config(["episodes=3", "resume=auto"])
    with pytest.raises(ConfigError, match="env.hidden=128 is not allowed"):  # a caller that knows no command line: every key
        check_run_dir(tmp_path, "auto", cfg)
    assert check_run_dir(tmp_path, "auto", cfg, explicit_keys(["episodes=3", "resume=auto"])) == "skip"


def test_a_sweep_with_resume_auto_refuses_a_finished_run_of_another_config(tmp_path):
    train_in_process(tmp_path / "seed1", "seed=1", "episodes=3", "checkpoint_every=0")
    before = snapshot(tmp_path)
    sweep = ["-m", "seed=0,1", "episodes=3", "resume=auto", f"hydra.sweep.dir={tmp_path}", "hydra.sweep.subdir=seed${seed}"]
    assert refusal(*sweep, "eta=0.5") == (
        f"eta=0.5 is not allowed with resume: {tmp_path / 'seed1'} was trained with eta=1.0; "
        "rerun with eta=1.0, or choose another run directory"
    )
    assert check(sweep, CONFIG_DIR).actions == {"new": 1, "skip": 1}
    assert snapshot(tmp_path) == before


def test_explicit_keys_are_the_run_configs_own():
    assert explicit_keys(["eta=0.5", "+cell=cartpole-dpg", "method=reinforce", "~x", "hydra.run.dir=R",
                          "hydra/launcher=joblib", "env@foo=bar"]) == ("eta", "cell", "method", "x", "env")


# The committed runs (results/runs/) were trained by earlier versions, some before a default
# changed (eta_sweep's runs before method.surprisal_clip=auto): rerunning a preset skips them all.
# The fast tier checks one preset of each family's runs (PG, DQN); the eta_sweep runs' older default is
# checked on one run below, and every other preset in the slow tier.
SLOW = pytest.mark.slow  # a few seconds a preset (eta_sweep's 540 jobs: 6-11 s on a loaded machine)
PRESETS = [("study", "study", 70), ("dqn_study", "dqn", 60), pytest.param("eta_sweep", "eta_sweep", 540, marks=SLOW),
           pytest.param("continuous", "continuous", 75, marks=SLOW),
           pytest.param("relative_temperature", "eta_sweep", 640, marks=SLOW), pytest.param("eta_controls", "eta_sweep", 320, marks=SLOW),
           pytest.param("dqn_eta_sweep", "dqn", 120, marks=SLOW), pytest.param("ppo_loop", "ppo_loop", 525, marks=SLOW)]


@pytest.mark.parametrize("preset,runs,jobs", PRESETS)
def test_rerunning_a_preset_skips_every_committed_run(preset, runs, jobs):
    checked = check(["-m", f"+experiment={preset}", f"hydra.sweep.dir={ROOT / 'results' / 'runs' / runs}"], CONFIG_DIR)
    assert checked.actions == {"skip": jobs}


def test_committed_runs_predate_a_default_that_a_full_comparison_would_refuse():
    # What the test above guards: the eta_sweep runs' configs differ from today's in a default.
    run_dir = ROOT / "results/runs/eta_sweep/cartpole/normalize_advantage=False/dpg/eta=1/seed=0"
    cfg = compose_config(["+experiment=eta_sweep", "env=cartpole", "+arm=dpg-eta1", "seed=0", "method.normalize_advantage=false"])
    with pytest.raises(ConfigError, match="method.surprisal_clip=auto is not allowed with resume"):
        check_run_dir(run_dir, "auto", cfg)


# The scenario, as a user types it.
@pytest.mark.slow
def test_train_py_refuses_to_call_a_finished_run_of_another_eta_done(tmp_path):
    run_dir = tmp_path / "R"
    train_in_process(run_dir, "episodes=3")  # the finished run the commands below find
    before = snapshot(run_dir)
    again = train_command("episodes=3", "eta=0.5", "resume=true", f"hydra.run.dir={run_dir}", cwd=tmp_path)
    assert again.returncode == 2
    assert again.stderr.strip().splitlines() == [
        f"error: eta=0.5 is not allowed with resume: {run_dir} was trained with eta=1.0; rerun with eta=1.0, or choose another run directory"
    ]
    assert "already finished" not in again.stdout
    same = train_command("episodes=3", "resume=true", f"hydra.run.dir={run_dir}", cwd=tmp_path, check=True)
    assert same.stdout.strip() == f"already finished: {run_dir}"
    assert snapshot(run_dir) == before

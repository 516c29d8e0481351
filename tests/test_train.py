"""train.py end to end: learning smoke runs, outputs, determinism, resume, sweeps, bad input."""

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from torchrl_delight.study.cli import check_command_line
from torchrl_delight.study.config import ConfigError
from torchrl_delight.study.runlog import BASE_COLUMNS, SUMMARY_KEYS
from training import (
    CONFIG_DIR,
    ROOT,
    compose_config,
    metrics,
    refused_in_process,
    summary,
    train_command,
    train_in_process,
    without_wall_time,
)

RANDOM_CARTPOLE_LENGTH = 22  # mean episode length of a uniform random policy


def assert_complete(run_dir, episodes):
    rows = metrics(run_dir)
    assert [int(r["episode"]) for r in rows] == list(range(1, episodes + 1))
    assert set(BASE_COLUMNS) <= set(rows[0]) and "wall_seconds" in rows[0]
    assert all(r["return"] != "" and r["gate_mean"] != "" for r in rows)
    result = summary(run_dir)
    assert set(SUMMARY_KEYS) <= set(result)
    assert result["episodes"] == episodes
    assert result["env_steps"] == sum(int(r["length"]) for r in rows)
    assert result["final_mean50_length"] == pytest.approx(float(rows[-1]["mean50_length"]))
    return rows, result


@pytest.mark.slow
def test_cartpole_dpg_learns(tmp_path):
    result = train_in_process(tmp_path, "method=dpg", "episodes=400", "seed=0")
    rows, _ = assert_complete(tmp_path, 400)
    assert result["final_mean50_length"] > 3 * RANDOM_CARTPOLE_LENGTH
    assert 0 < float(rows[-1]["gate_mean"]) < 1 and float(rows[-1]["entropy"]) > 0


@pytest.mark.slow
def test_cartpole_delight_dqn_learns(tmp_path):
    # seed 0: mean50 length 146 after 180 episodes (204 after 200); random play 22
    result = train_in_process(tmp_path, "method=delight_dqn", "episodes=180", "seed=0")
    rows, _ = assert_complete(tmp_path, 180)
    assert result["final_mean50_length"] > 4 * RANDOM_CARTPOLE_LENGTH
    assert float(rows[-1]["epsilon"]) < float(rows[0]["epsilon"]) and int(rows[-1]["updates"]) > 0


def test_same_seed_same_metrics_for_both_families(tmp_path):
    for method, extra in (("dpg", []), ("delight_dqn", ["method.learning_starts=64"])):
        a = train_in_process(tmp_path / f"{method}-a", f"method={method}", "episodes=15", *extra)
        b = train_in_process(tmp_path / f"{method}-b", f"method={method}", "episodes=15", *extra)
        assert without_wall_time(metrics(tmp_path / f"{method}-a")) == without_wall_time(metrics(tmp_path / f"{method}-b"))
        assert a["final_mean50_return"] == b["final_mean50_return"]
    assert int(metrics(tmp_path / "delight_dqn-a")[-1]["updates"]) > 0  # the runs agree while learning
    other = train_in_process(tmp_path / "dpg-seed1", "method=dpg", "episodes=15", "seed=1")
    assert without_wall_time(metrics(tmp_path / "dpg-seed1")) != without_wall_time(metrics(tmp_path / "dpg-a"))
    assert other["seed"] == 1


def test_every_episode_trained_on_is_logged_when_batches_do_not_divide_the_run(tmp_path, monkeypatch):
    from torchrl_delight.study.trainers import pg as train_pg

    trained_on = []
    update = train_pg.update
    monkeypatch.setattr(train_pg, "update", lambda loss, opt, batch, active: trained_on.append(int(batch["next", "done"][batch["collector", "mask"]].sum())) or update(loss, opt, batch, active))
    train_in_process(tmp_path, "method=dpg", "episodes=10", "episodes_per_batch=4")
    assert trained_on == [4, 4, 2]
    assert len(metrics(tmp_path)) == 10


def test_gated_and_vanilla_configs_differ_in_the_gate_alone():
    for gated, vanilla in (("dpg", "reinforce"), ("delight_dqn", "dqn")):
        a = compose_config([f"method={gated}"]).method
        b = compose_config([f"method={vanilla}"]).method
        diff = {k for k in set(a) | set(b) if a.get(k) != b.get(k)}
        assert diff == {"name", "gate"}, diff


@pytest.mark.slow
# Long enough that the run is still going when it is killed (0.3 s after its first checkpoint)
# and learns after the checkpoint it resumes from (DQN's first update after 1,000 env steps, about 45 episodes).
@pytest.mark.parametrize("method, episodes", [("dpg", 300), ("delight_dqn", 100)])
def test_kill_and_resume_gives_the_uninterrupted_metrics(tmp_path, method, episodes):
    args = [f"method={method}", f"episodes={episodes}", "checkpoint_every=10", "progress=false"]
    full, cut = tmp_path / "full", tmp_path / "cut"
    train_in_process(full, *args)  # the reference run: what is under test is the killed command and its resume
    process = subprocess.Popen(
        [sys.executable, str(ROOT / "train.py"), *args, f"hydra.run.dir={cut}"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while not (cut / "checkpoint.pt").exists() and time.time() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    process.send_signal(signal.SIGKILL)
    process.wait()
    rows_at_kill = len(metrics(cut))
    assert rows_at_kill < episodes, "the run finished before it could be killed"
    assert not (cut / "summary.json").exists()
    resumed = train_command(*args, f"hydra.run.dir={cut}", "resume=true", check=True)
    assert "results in" in resumed.stdout
    assert without_wall_time(metrics(cut)) == without_wall_time(metrics(full))
    assert summary(cut)["final_mean50_return"] == summary(full)["final_mean50_return"]


def test_resume_auto_skips_a_finished_run(tmp_path):
    train_in_process(tmp_path, "episodes=5")
    before = (tmp_path / "metrics.csv").read_bytes()
    again = train_in_process(tmp_path, "episodes=5", "resume=auto")
    assert again == summary(tmp_path)
    assert (tmp_path / "metrics.csv").read_bytes() == before


@pytest.mark.slow
def test_multirun_of_two_seeds_and_two_etas_writes_four_runs(tmp_path):
    result = train_command(
        "-m", "seed=0,1", "eta=0.3,3", "episodes=10", "progress=false", f"hydra.sweep.dir={tmp_path}", check=True
    )
    runs = sorted(p.parent for p in tmp_path.glob("*/summary.json"))
    assert len(runs) == 4, result.stdout
    assert {(summary(r)["seed"], summary(r)["eta"]) for r in runs} == {(0, 0.3), (0, 3.0), (1, 0.3), (1, 3.0)}
    for run_dir in runs:
        assert_complete(run_dir, 10)


@pytest.mark.slow
def test_a_failing_job_does_not_stop_the_others(tmp_path):
    # seed=1 was interrupted, and its checkpoint holds weights of another shape: a whole archive
    # with the run's config, so the up-front check passes it and the job itself fails on restoring it.
    interrupted = tmp_path / "episodes=5,seed=1"
    train_in_process(interrupted, "episodes=2", "seed=1", "checkpoint_every=2")
    (interrupted / "summary.json").unlink()
    checkpoint = torch.load(interrupted / "checkpoint.pt", weights_only=True)
    checkpoint["member"]["params"][0] = checkpoint["member"]["params"][0].t().contiguous()
    torch.save(checkpoint, interrupted / "checkpoint.pt")
    result = train_command("-m", "seed=0,1,2", "episodes=5", "checkpoint_every=2", "resume=auto", "progress=false",
                           f"hydra.sweep.dir={tmp_path}")
    assert result.returncode != 0
    assert "written by another version of train.py or for another network" in result.stderr
    assert (tmp_path / "episodes=5,seed=0" / "summary.json").exists()
    assert (tmp_path / "episodes=5,seed=2" / "summary.json").exists()
    assert not (interrupted / "summary.json").exists() and len(metrics(interrupted)) == 2


BAD_INPUTS = [
    (["env=pong"], "env=pong is not allowed: choose one of acrobot, cartpole, digits, dmc_cartpole_swingup, dmc_cheetah_run, "
                   "dmc_finger_spin, dmc_hopper_hop, dmc_pendulum_swingup, dmc_reacher_easy, dmc_walker_walk, halfcheetah, "
                   "inverted_double_pendulum, inverted_pendulum, lunarlander, lunarlander_continuous, mountaincar, pendulum, reverse"),
    (["method=a2c"], "method=a2c is not allowed: choose one of async_dg, async_is, async_is_uncapped, async_pg, async_ppo, async_supervised, "
                     "async_vtrace, delight_dqn, dpg, dpg_relative, dpg_shuffled, dqn, ppo, ppo_dg, ppo_pg, reinforce, reinforce_entropy"),
    (["eta=0"], "eta=0 is not allowed: must be a finite positive number"),
    (["eta=-1"], "eta=-1 is not allowed: must be a finite positive number"),
    (["eta=inf"], "eta=inf is not allowed: must be a finite positive number"),
    (["eta=abc"], "eta=abc is not allowed: must be a finite positive number"),
    (["episodes=0"], "episodes=0 is not allowed: must be a positive integer"),
    (["env.hidden=-3"], "env.hidden=-3 is not allowed: must be a positive integer"),
    (["env.lr_policy=0"], "env.lr_policy=0 is not allowed: must be a finite positive number"),
    (["env.lr_value=-1e-3"], "env.lr_value=-1e-3 is not allowed: must be a finite positive number"),
    (["method=dqn", "env.id=Pendulum-v1"], "method=dqn is not allowed on env.id='Pendulum-v1': its actions are continuous and dqn needs discrete ones"),
    (["env=pendulum", "method=reinforce_entropy"], "method.entropy_bonus='matched' is not allowed on env.id='Pendulum-v1': the tanh-Gaussian policy has no closed-form entropy"),
    (["env_steps=0"], "env_steps=0 is not allowed: must be a positive integer"),
    (["env=pendulum", "env.env_steps=null"], "env.episodes=None is not allowed with env.env_steps=None: env=pendulum needs a budget"),
    (["env=pendulum", "method=ppo", "method.minibatch_size=4096"], "method.minibatch_size=4096 is not allowed: must be at most method.rollout_steps (2048)"),
    (["env=pendulum", "method=ppo", "method.epochs=0"], "method.epochs=0 is not allowed: must be a positive integer"),
    (["env=pendulum", "method=ppo", "method.entropy_coef=-0.1"], "method.entropy_coef=-0.1 is not allowed: must be a finite number >= 0"),
    (["method.advantage=td"], "method.advantage=td is not allowed: choose one of mc, gae"),
    (["method.gae_lambda=2"], "method.gae_lambda=2 is not allowed: must be a number in [0, 1]"),
    (["method.surprisal_clip=-1"], "method.surprisal_clip=-1 is not allowed: must be a finite positive number"),
    (["env=mountaincar", "env.reward_shaping=height"], "env.reward_shaping=height is not allowed: choose one of none, speed, speed_height, speed_height_goal"),
    (["method=dqn", "method.diagnostics_every=0"], "method.diagnostics_every=0 is not allowed: must be a positive integer"),
    (["optim.fused=maybe"], "optim.fused=maybe is not allowed: choose one of true, false"),
    (["method.surprisal_pairing=random"], "method.surprisal_pairing=random is not allowed: choose one of own, shuffled"),
    (["method.entropy_bonus=yes"], "method.entropy_bonus=yes is not allowed: choose one of none, matched"),
    (["method.temperature=scaled"], "method.temperature=scaled is not allowed: choose one of absolute, relative"),
    (["method=dqn", "method.temperature_floor=0"], "method.temperature_floor=0 is not allowed: must be a finite positive number"),
    (["-m", "seed=0,1", "eta=1,-2"], "eta=-2 is not allowed: must be a finite positive number"),
    (["-m", "hydra.sweep.subdir=a=b"], "'hydra.sweep.subdir=a=b' is not a valid override: mismatched input '='"),
]


@pytest.mark.parametrize("argv, message", BAD_INPUTS)
def test_bad_input_is_refused_before_anything_runs(argv, message):
    with pytest.raises(ConfigError) as info:
        check_command_line(argv, CONFIG_DIR)
    assert str(info.value).startswith(message)


def test_sweep_configs_are_composed_once_per_structure_and_equal_hydras():
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    from torchrl_delight.study.cli import _compose, job_configs

    jobs = [
        [f"method={method}", f"seed={seed}", f"eta={eta}", "episodes=7", "env.lr_policy=0.01", "+experiment=study"]
        for method in ("dpg", "dqn") for seed in (0, 1) for eta in (0.3, 3)
    ] + [["env=acrobot", "seed=5", "buffer.prioritized=true", "env.reward_shaping=null"]]
    jobs += [["seed=2", "hydra/launcher=joblib", f"hydra.launcher.n_jobs={n}", "progress=false"] for n in (1, 2)]
    composes = []

    def counted_compose(job):
        composes.append(job)
        return _compose(job, CONFIG_DIR)

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3", job_name="check"):
        fast = [OmegaConf.to_container(cfg) for cfg in job_configs(jobs, CONFIG_DIR, counted_compose)]
        slow = [OmegaConf.to_container(_compose(job, CONFIG_DIR)) for job in jobs]
    GlobalHydra.instance().clear()
    # Hydra's own settings are a structure of their own: the two launcher jobs are composed each.
    assert len(composes) == 2 + 1 + 2
    assert fast == slow  # what Hydra records of each command line (its overrides, the run directory's name) included
    assert [cfg["seed"] for cfg in fast[:4]] == [0, 0, 1, 1] and fast[1]["eta"] == 3 and fast[4]["method"]["name"] == "dqn"
    assert fast[1]["hydra"]["job"]["override_dirname"] == "+experiment=study,env.lr_policy=0.01,episodes=7,eta=3,method=dpg,seed=0"


@pytest.mark.slow  # 320 configs checked
def test_the_control_preset_checks_every_run_it_would_train():
    assert check_command_line(["-m", "+experiment=eta_controls"], CONFIG_DIR) == 10 * 2 * 2 * 8


@pytest.mark.slow  # 640 configs checked
def test_the_relative_temperature_preset_checks_every_run_it_would_train():
    # 4 tasks x (7 relative etas + vanilla) x 2 advantage settings x 10 seeds
    assert check_command_line(["-m", "+experiment=relative_temperature"], CONFIG_DIR) == 4 * 8 * 2 * 10


@pytest.mark.slow  # 75 configs checked
def test_the_continuous_preset_checks_every_run_it_would_train():
    assert check_command_line(["-m", "+experiment=continuous"], CONFIG_DIR) == 5 * 5 * 3


def test_checking_a_command_line_imports_no_torch():
    # train.py imports only torch-free modules until a run starts, so a bad value is
    # reported without waiting for torch and TorchRL to load.
    code = (
        "import sys, train; from torchrl_delight.study.cli import check_command_line; "
        "check_command_line(['env=acrobot', 'method=dqn', 'hydra.run.dir=/nonexistent/x'], train.CONFIG_DIR); "
        "print([m for m in ('torch', 'torchrl', 'tensordict') if m in sys.modules])"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"


REPRESENTATIVE_BAD_INPUTS = [BAD_INPUTS[0], BAD_INPUTS[4], BAD_INPUTS[10], BAD_INPUTS[-1]]


@pytest.mark.slow
@pytest.mark.parametrize("argv, message", REPRESENTATIVE_BAD_INPUTS)
def test_bad_input_command_prints_one_line_and_writes_nothing(tmp_path, argv, message):
    run_dir = tmp_path / "run"
    result = train_command(*argv, f"hydra.run.dir={run_dir}", f"hydra.sweep.dir={run_dir}")
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith(f"error: {message}")
    assert not run_dir.exists()


@pytest.mark.parametrize("argv, message", REPRESENTATIVE_BAD_INPUTS)
def test_train_py_refuses_bad_input_in_one_line_with_exit_code_2(tmp_path, argv, message):
    # train.py's own refusal path, run in this process (the command above, without a Python start-up).
    run_dir = tmp_path / "run"
    code, stdout, stderr = refused_in_process(*argv, f"hydra.run.dir={run_dir}", f"hydra.sweep.dir={run_dir}")
    assert code == 2 and stdout == ""
    assert stderr.strip().splitlines() == [stderr.strip()]
    assert stderr.startswith(f"error: {message}")
    assert not run_dir.exists()


def test_resume_without_a_run_is_refused_and_writes_nothing(tmp_path):
    code, _, stderr = refused_in_process("resume=true", f"hydra.run.dir={tmp_path / 'empty'}")
    assert code == 2
    assert stderr.strip() == f"error: resume=true is not allowed: {tmp_path / 'empty'} holds no run to resume (no checkpoint.pt)"
    assert not (tmp_path / "empty").exists()


def test_new_run_over_an_existing_one_is_refused_and_leaves_it_intact(tmp_path):
    train_in_process(tmp_path, "episodes=5")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    code, _, stderr = refused_in_process("episodes=7", f"hydra.run.dir={tmp_path}")
    assert code == 2 and "already holds a run" in stderr and len(stderr.strip().splitlines()) == 1
    # The run's own check refuses it too (a sweep's job, which the up-front check does not cover).
    with pytest.raises(ConfigError, match="already holds a run"):
        train_in_process(tmp_path, "episodes=7")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == before


def test_default_command_reaches_every_task_and_method():
    for env in ("cartpole", "lunarlander", "acrobot", "mountaincar"):
        for method in ("dpg", "reinforce", "delight_dqn", "dqn"):
            assert check_command_line([f"env={env}", f"method={method}", "hydra.run.dir=/nonexistent/x"], CONFIG_DIR) == 1
    for env in ("pendulum", "lunarlander_continuous", "inverted_pendulum", "inverted_double_pendulum", "halfcheetah"):
        for method in ("dpg", "reinforce", "ppo"):
            assert check_command_line([f"env={env}", f"method={method}", "hydra.run.dir=/nonexistent/x"], CONFIG_DIR) == 1


# Env steps before DQN's first update: the second episode learns (seed 0's first two episodes take
# 2 x 500 steps on Acrobot and 2 x 200 on MountainCar; LunarLander's are about 90 steps each).
LEARNING_STARTS = {"lunarlander": 32, "acrobot": 800, "mountaincar": 300}


@pytest.mark.parametrize("env", ["lunarlander", "acrobot", "mountaincar"])
def test_other_tasks_run_a_few_episodes(tmp_path, env):
    for method, extra in (("dpg", []), ("delight_dqn", [f"method.learning_starts={LEARNING_STARTS[env]}"])):
        result = train_in_process(tmp_path / method, f"env={env}", f"method={method}", "episodes=2", *extra)
        assert result["episodes"] == 2 and math.isfinite(result["final_mean50_return"])
    assert int(metrics(tmp_path / "delight_dqn")[-1]["updates"]) > 0
    if env == "mountaincar":
        rows = metrics(tmp_path / "delight_dqn")
        assert all(float(r["return"]) == -float(r["length"]) for r in rows)  # true reward: -1 per step
        assert all(float(r["shaped_return"]) != float(r["return"]) for r in rows)


def test_tensorboard_logger_writes_events(tmp_path):
    train_in_process(tmp_path, "episodes=3", "logger=tensorboard")
    assert list(tmp_path.rglob("events.out.tfevents.*"))


def test_prioritized_replay_option_trains(tmp_path):
    result = train_in_process(
        tmp_path, "method=delight_dqn", "episodes=5", "buffer.prioritized=true", "method.learning_starts=32"
    )
    assert int(metrics(tmp_path)[-1]["updates"]) > 0 and math.isfinite(result["final_mean50_return"])
    assert torch.isfinite(torch.tensor(float(metrics(tmp_path)[-1]["loss"])))


@pytest.mark.slow  # python train.py with nothing but a budget
def test_default_command_runs_and_says_where_results_went(tmp_path):
    result = train_command("episodes=3", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    line = result.stdout.strip().splitlines()[-1]
    run_dir = Path(line.split("results in ")[-1])
    assert run_dir.is_absolute() and (run_dir / "summary.json").exists()
    assert summary(run_dir)["env"] == "cartpole" and summary(run_dir)["method"] == "dpg"

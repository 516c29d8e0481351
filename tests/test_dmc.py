"""The DeepMind Control Suite as train.py's tasks (the dmc extra): the Gymnasium adapter, its
checkpointable state, the config check, and train.py's PPO on a suite task."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

pytest.importorskip("dm_control", reason="the dmc extra is not installed")

from torchrl_delight.study.config import ConfigError, validate  # noqa: E402
from torchrl_delight.study.envs import describe, make_gym_env, needs_dmc, needs_mujoco  # noqa: E402
from torchrl_delight.study.envs.dmc import TASKS, DMControlEnv, _suite  # noqa: E402
from torchrl_delight.study.envs.slots import make_slots  # noqa: E402
from training import CONFIG_DIR, ROOT, compose_config, metrics, summary, train_command, train_in_process, without_wall_time  # noqa: E402

CHEETAH = "dm_control/cheetah-run-v0"
CONF_NAMES = {
    "dmc_cartpole_swingup": "dm_control/cartpole-swingup-v0", "dmc_cheetah_run": CHEETAH,
    "dmc_finger_spin": "dm_control/finger-spin-v0", "dmc_hopper_hop": "dm_control/hopper-hop-v0",
    "dmc_pendulum_swingup": "dm_control/pendulum-swingup-v0", "dmc_reacher_easy": "dm_control/reacher-easy-v0",
    "dmc_walker_walk": "dm_control/walker-walk-v0",
}


def actions(n, size, seed=0):
    return np.random.default_rng(seed).uniform(-1, 1, (n, size)).astype(np.float32)


def run(env, seed, steps):
    """Observations and rewards of ``steps`` random-action steps from ``reset(seed=seed)``."""
    obs = [env.reset(seed=seed)[0]]
    rewards = []
    for action in actions(steps, env.action_space.shape[0]):
        o, r, terminated, truncated, _ = env.step(action)
        assert not (terminated or truncated)
        obs.append(o)
        rewards.append(r)
    return np.array(obs), np.array(rewards)


def test_the_table_the_config_check_reads_is_each_suite_tasks_spec():
    assert set(CONF_NAMES.values()) == set(TASKS) and {"dm_control/cheetah-run-v0", "dm_control/walker-walk-v0"} <= set(TASKS)
    for env_id in TASKS:
        env = make_gym_env(env_id)
        space, actions_ = env.observation_space, env.action_space
        assert isinstance(space, gym.spaces.Box) and space.dtype == np.float64 and space.shape == (describe(env_id)["observation_size"],)
        assert isinstance(actions_, gym.spaces.Box) and actions_.dtype == np.float32
        spec = env.unwrapped._env.action_spec()  # dm_control's own env
        assert describe(env_id) == {
            "observation_size": sum(int(np.prod(s.shape)) for s in env.unwrapped._env.observation_spec().values()),
            "n_actions": None, "action_size": spec.shape[0], "action_low": spec.minimum.tolist(),
            "action_high": spec.maximum.tolist(), "max_episode_steps": 1000,
        }
        assert env.spec.max_episode_steps == env.unwrapped.step_limit == 1000
        assert needs_dmc(env_id) and not needs_mujoco(env_id)
        env.close()
    assert not needs_dmc("HalfCheetah-v5") and not needs_dmc("Pendulum-v1") and not needs_dmc("no-such-id")


def test_observations_are_the_suites_dict_flattened_in_order_and_seeds_are_the_suites():
    env = make_gym_env("dm_control/walker-walk-v0")  # its "height" is a scalar
    assert env.unwrapped.observation_keys == ("orientations", "height", "velocity")
    obs, rewards = run(env, seed=7, steps=30)
    suite_env = _suite().load("walker", "walk", task_kwargs={"random": 7})
    timestep = suite_env.reset()
    expected, expected_rewards = [timestep.observation], []
    for action in actions(30, 6):
        timestep = suite_env.step(action)
        expected.append(timestep.observation)
        expected_rewards.append(timestep.reward)
    flat = [np.concatenate([np.ravel(o[key]) for key in ("orientations", "height", "velocity")]) for o in expected]
    np.testing.assert_array_equal(obs, np.array(flat))
    np.testing.assert_array_equal(rewards, np.array(expected_rewards))


def test_same_seed_same_actions_same_trajectory_and_unseeded_resets_continue_the_stream():
    first, second = make_gym_env(CHEETAH), make_gym_env(CHEETAH)
    a, b = run(first, 3, 100), run(second, 3, 100)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(run(second, 4, 1)[0][0], a[0][0])
    run(second, 3, 100)
    np.testing.assert_array_equal(first.reset()[0], second.reset()[0])  # the next episode, from the same stream
    assert not np.array_equal(first.reset()[0], a[0][0])


def test_an_episode_is_1000_steps_and_ends_truncated():
    for env in (make_gym_env("dm_control/pendulum-swingup-v0"), DMControlEnv("pendulum", "swingup")):  # wrapped, and alone
        env.reset(seed=0)
        ends = []
        for t, action in enumerate(actions(1000, 1), 1):
            _, reward, terminated, truncated, _ = env.step(action)
            assert 0.0 <= reward <= 1.0
            if terminated or truncated:
                ends.append((t, terminated, truncated))
        assert ends == [(1000, False, True)]
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(actions(1, 1)[0])


def plain(state):
    """``state`` through a weights-only checkpoint (tensors and plain containers only)."""
    path = f"/tmp/dmc-state-{os.getpid()}.pt"
    torch.save(state, path)
    try:
        return torch.load(path, weights_only=True)
    finally:
        os.unlink(path)


def step_slots(slots, moves):
    out = []
    for action in moves:
        obs, reward, terminated, truncated = slots.step(np.array([0]), action[None])
        out.append((obs.copy(), reward.copy(), terminated.copy(), truncated.copy()))
    return out


def assert_same_steps(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for u, v in zip(x, y):
            np.testing.assert_array_equal(u, v)


def test_the_random_stream_checkpointed_between_episodes_gives_the_same_next_episode():
    moves = actions(1000, 6)
    slots = make_slots(CHEETAH, 1)
    slots.reset(0, seed=11)
    step_slots(slots, moves)
    state = plain(slots.rng_state(0))
    assert slots.episode_state(0) is None  # no episode in progress
    expected = (slots.reset(0), step_slots(slots, moves[:50]))
    restored = make_slots(CHEETAH, 1)
    restored.set_rng_state(0, state)
    np.testing.assert_array_equal(restored.reset(0), expected[0])
    assert_same_steps(step_slots(restored, moves[:50]), expected[1])


@pytest.mark.parametrize("env_id", [CHEETAH, "dm_control/reacher-easy-v0"])  # reacher: its target is in its model
def test_an_episode_checkpointed_mid_way_continues_exactly(env_id):
    size = describe(env_id)["action_size"]
    moves = actions(1000, size, seed=1)
    slots = make_slots(env_id, 1)
    slots.reset(0, seed=5)
    before = step_slots(slots, moves[:300])
    rng, episode = plain(slots.rng_state(0)), plain(slots.episode_state(0))
    rest = step_slots(slots, moves[300:])
    assert rest[-1][3].tolist() == [True] and not any(step[3][0] for step in rest[:-1])  # truncated at step 1000
    after = slots.reset(0)
    restored = make_slots(env_id, 1)
    restored.set_rng_state(0, rng)
    current = restored.set_episode_state(0, episode)
    assert current.dtype == np.float32
    np.testing.assert_array_equal(current, before[-1][0][0])
    assert_same_steps(step_slots(restored, moves[300:]), rest)
    np.testing.assert_array_equal(restored.reset(0), after)
    assert restored.rng_state(0) == slots.rng_state(0)


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "CartPole-v1"])  # Gymnasium's; compiled slots
def test_other_tasks_slots_keep_no_episode_state(env_id):
    slots = make_slots(env_id, 1)
    slots.reset(0, seed=0)
    assert slots.episode_state(0) is None


def test_the_config_check_takes_dmc_envs_without_importing_dm_control():
    code = (
        "import sys; from pathlib import Path; from torchrl_delight.study.cli import check_command_line; "
        f"n = check_command_line(['-m', 'env=dmc_cheetah_run,dmc_walker_walk', 'method=ppo'], Path({str(CONFIG_DIR)!r})); "
        "print(n, [m for m in ('dm_control', 'mujoco', 'torch') if m in sys.modules])"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert result.stdout.splitlines() == ["2 []"]


@pytest.mark.parametrize("name", CONF_NAMES)
def test_each_dmc_conf_is_its_task_at_halfcheetahs_settings(name):
    cfg = compose_config([f"env={name}", "method=ppo"])
    assert (cfg.env.name, cfg.env.id, cfg.env.env_steps, cfg.env.episodes, cfg.env.hidden) == (name, CONF_NAMES[name], 1_000_000, None, 256)
    assert (cfg.env.gamma, cfg.env.lr_policy, cfg.env.lr_value, cfg.env.reward_shaping) == (0.99, 3.0e-4, 1.0e-3, "none")
    validate(cfg)


def test_policy_gradient_methods_are_allowed_on_a_suite_task_and_dqn_is_refused():
    validate(compose_config(["env=dmc_walker_walk", "method=dpg"]))
    with pytest.raises(ConfigError, match="method=dqn is not allowed on env.id='dm_control/walker-walk-v0': its actions are continuous"):
        validate(compose_config(["env=dmc_walker_walk", "method=dqn"]))


def test_a_dmc_env_without_the_dmc_extra_is_refused_in_one_line(tmp_path):
    result = train_command("env=dmc_cheetah_run", "method=ppo", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path,
                           missing=["dm_control"])
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == (
        "error: env.id='dm_control/cheetah-run-v0' needs the dmc extra, which is not installed: pip install -e \".[dmc]\""
    )
    assert result.stdout == "" and list(tmp_path.iterdir()) == []


TWO_ROLLOUTS = ["method=ppo", "method.rollout_steps=1000", "method.minibatch_size=100", "method.epochs=2", "env_steps=2000"]


@pytest.mark.parametrize("method, budget", [("ppo", ["method.rollout_steps=500", "method.minibatch_size=250", "method.epochs=1",
                                                     "env_steps=1000"]), ("dpg", ["episodes=1"])])
def test_a_short_run_on_a_suite_task(tmp_path, method, budget):
    result = train_in_process(tmp_path, "env=dmc_pendulum_swingup", f"method={method}", *budget)
    assert (result["episodes"], result["env_steps"], result["env_id"]) == (1, 1000, "dm_control/pendulum-swingup-v0")
    (row,) = metrics(tmp_path)
    assert int(row["length"]) == 1000 and 0.0 <= float(row["return"]) <= 1000.0


def sweep_args(sweep_dir, *extra):
    return ["-m", "seed=0,1", "population.size=2", "env=dmc_cheetah_run", *TWO_ROLLOUTS,
            "checkpoint_every=1", "progress=false", f"hydra.sweep.dir={sweep_dir}", "hydra.sweep.subdir=seed${seed}", *extra]


def kill_after_first_checkpoints(args, run_dirs, log, timeout=300):
    """Start ``python train.py *args``; kill it (SIGKILL, its whole session) once every run has a checkpoint."""
    env = {**os.environ, "RL_WARNINGS": "False", "PYTHONUNBUFFERED": "1"}
    with open(log, "w") as output:
        process = subprocess.Popen([sys.executable, str(ROOT / "train.py"), *args], cwd=ROOT, env=env,
                                   stdout=output, stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + timeout
        try:
            while not all((d / "checkpoint.pt").exists() for d in run_dirs):
                assert process.poll() is None, Path(log).read_text()
                assert time.monotonic() < deadline, "no checkpoints"
                time.sleep(0.01)
            os.killpg(process.pid, signal.SIGKILL)
        finally:
            process.wait()
    return process.returncode


@pytest.mark.slow
def test_a_dmc_ppo_population_killed_after_a_checkpoint_resumes_to_the_uninterrupted_metrics(tmp_path):
    # Two rollouts of 1,000 steps: the checkpoint after the first episode falls between two
    # episodes, where the PPO collector's checkpoint (the env's random stream) continues exactly.
    full, cut = tmp_path / "full", tmp_path / "cut"
    train_command(*sweep_args(full), check=True)
    dirs = [cut / "seed0", cut / "seed1"]
    assert kill_after_first_checkpoints(sweep_args(cut), dirs, tmp_path / "killed.log") == -signal.SIGKILL
    assert not any((d / "summary.json").exists() for d in dirs)
    assert all(torch.load(d / "checkpoint.pt", weights_only=True)["episode"] == 1 for d in dirs)
    train_command(*sweep_args(cut, "resume=auto"), check=True)
    for name in ("seed0", "seed1"):
        assert summary(cut / name)["env_steps"] == summary(full / name)["env_steps"] == 2000
        assert without_wall_time(metrics(cut / name)) == without_wall_time(metrics(full / name))
    assert metrics(full / "seed0") != metrics(full / "seed1")

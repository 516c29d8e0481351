"""Population mode: a sweep's runs trained together, each exactly the algorithm of its solo run."""

import copy
import os
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from torchrl_delight.study.app import run_population
from torchrl_delight.study.cli import check_command_line
from torchrl_delight.study.config import ConfigError
from torchrl_delight.study.envs import describe
from torchrl_delight.study.modules import make_actor, make_critic, make_q_network
from torchrl_delight.study.replay import TransitionBuffer
from torchrl_delight.study.trainers.dqn import copy_target, gradient_step
from torchrl_delight.study.trainers.losses import make_dqn_loss, make_pg_loss
from torchrl_delight.study.trainers.optim import MemberAdam
from torchrl_delight.study.trainers.pg import make_collector, update
from training import CONFIG_DIR, compose_config, metrics, summary, train_command, train_in_process, without_wall_time

MEMBERS = [(0, 1.0), (1, 0.3), (2, 3.0)]  # (seed, eta)


def population(members, *overrides, member_overrides=None):
    member_overrides = member_overrides or [[] for _ in members]
    cfgs = [compose_config([f"seed={seed}", f"eta={eta}", *overrides, *own]) for (seed, eta), own in zip(members, member_overrides)]
    seeds = [seed for seed, _ in members]
    actor, critic = make_actor(4, 2, 32, seeds), make_critic(4, 32, seeds)
    task = describe(cfgs[0].env.id)
    loss = make_pg_loss(cfgs, actor, critic, task)
    optimizer = MemberAdam([(actor.parameters(), 1e-2), (critic.parameters(), 1e-2)], len(members))
    return loss, optimizer, make_collector(cfgs, actor, task)


@pytest.mark.parametrize("normalize", ["false", "true", "mixed"])
@pytest.mark.parametrize("method", ["dpg", "reinforce", "mixed"])
def test_one_population_update_equals_each_members_solo_update(method, normalize):
    methods = ["dpg", "reinforce", "dpg"] if method == "mixed" else [method] * len(MEMBERS)
    flags = ["true", "false", "false"] if normalize == "mixed" else [normalize] * len(MEMBERS)
    member_overrides = [[f"method={m}", f"method.normalize_advantage={f}"] for m, f in zip(methods, flags)]
    loss, optimizer, collector = population(MEMBERS, member_overrides=member_overrides)
    batch, _ = collector.collect([1] * len(MEMBERS))
    solos = [population([member], *overrides) for member, overrides in zip(MEMBERS, member_overrides)]
    outs = update(loss, optimizer, batch.clone(), [True] * len(MEMBERS))
    for k, (solo_loss, solo_optimizer, _) in enumerate(solos):
        row = batch[k : k + 1]
        row = row[:, : int(row["collector", "mask"].sum())]  # the member's own episode, unpadded
        solo_out = update(solo_loss, solo_optimizer, row.clone(), [True])[0]
        for key, value in solo_out.items():
            assert outs[k][key] == pytest.approx(value, rel=1e-5, abs=1e-6), key
        for mine, solo in zip(loss.parameters(), solo_loss.parameters()):
            torch.testing.assert_close(mine.grad[k], solo.grad[0], rtol=1e-4, atol=1e-6)
            torch.testing.assert_close(mine.detach()[k], solo.detach()[0], rtol=1e-5, atol=1e-6)


def dqn_population(members, *overrides):
    cfgs = [compose_config([f"seed={seed}", f"eta={eta}", *overrides]) for seed, eta in members]
    loss = make_dqn_loss(cfgs, make_q_network(4, 2, 32, [seed for seed, _ in members]))
    return loss, MemberAdam([(loss.parameters(), 1e-2)], len(members))


@pytest.mark.parametrize("method", ["delight_dqn", "dqn", "mixed"])
def test_one_dqn_population_update_equals_each_members_solo_update(method):
    methods = ["delight_dqn", "dqn", "delight_dqn"] if method == "mixed" else [method] * len(MEMBERS)
    cfgs = [compose_config([f"seed={seed}", f"eta={eta}", f"method={name}"]) for (seed, eta), name in zip(MEMBERS, methods)]
    loss = make_dqn_loss(cfgs, make_q_network(4, 2, 32, [seed for seed, _ in MEMBERS]))
    optimizer = MemberAdam([(loss.parameters(), 1e-2)], len(MEMBERS))
    buffer = TransitionBuffer(100, 4, seeds=[seed for seed, _ in MEMBERS])
    generator = torch.Generator().manual_seed(0)
    for t in range(60):
        for k in range(len(MEMBERS)):
            obs, next_obs = torch.randn(2, 4, generator=generator).numpy()
            buffer.add(k, obs, t % 2, float(k + t % 3), next_obs, t % 11 == 10, t % 13 == 12)
    for k in range(len(MEMBERS)):  # targets that differ from the online networks, as after training
        with torch.no_grad():
            for p in loss.target_value_network_params.values(True, True):
                p[k].mul_(0.5)
    batch = buffer.sample(16)
    out = gradient_step(loss, optimizer, batch.clone(), [True] * len(MEMBERS))
    for k, member in enumerate(MEMBERS):
        solo_loss, solo_optimizer = dqn_population([member], f"method={methods[k]}")
        with torch.no_grad():
            for p in solo_loss.target_value_network_params.values(True, True):
                p.mul_(0.5)
        solo_out = gradient_step(solo_loss, solo_optimizer, batch[k : k + 1].clone(), [True])
        for key in solo_out.keys():
            torch.testing.assert_close(out[key][k], solo_out[key][0], rtol=1e-5, atol=1e-6, msg=key)
        for mine, solo in zip(loss.parameters(), solo_loss.parameters()):
            torch.testing.assert_close(mine.grad[k], solo.grad[0], rtol=1e-4, atol=1e-6)
            torch.testing.assert_close(mine.detach()[k], solo.detach()[0], rtol=1e-5, atol=1e-6)
    gradient_step(loss, optimizer, batch, [False, True, False])
    assert optimizer.counts == [1, 2, 1]


def test_a_dqn_member_copies_its_own_target_only():
    loss, optimizer = dqn_population(MEMBERS, "method=delight_dqn")
    with torch.no_grad():
        for p in loss.parameters():
            p.add_(1.0)
    copy_target(loss, 1)
    for online, target in zip(loss.value_network_params.values(True, True), loss.target_value_network_params.values(True, True)):
        assert torch.equal(online[1], target[1]) and not torch.equal(online[0], target[0])


def test_a_member_that_sits_out_is_not_stepped():
    loss, optimizer, collector = population(MEMBERS)
    batch, stats = collector.collect([1, 0, 1])
    before = [p.detach().clone() for p in loss.parameters()]
    state_before = optimizer.member_state(1)
    update(loss, optimizer, batch, [True, False, True])
    for p, old in zip(loss.parameters(), before):
        assert torch.equal(p.detach()[1], old[1]) and not torch.equal(p.detach()[0], old[0])
    assert torch.equal(optimizer.member_state(1)["step"], state_before["step"])
    assert stats[1] == []


def train_members(tmp_path, name, members, *overrides):
    cfgs = [compose_config([f"seed={seed}", f"eta={eta}", *overrides]) for seed, eta in members]
    dirs = [Path(tmp_path) / name / f"seed={seed},eta={eta}" for seed, eta in members]
    run_population(cfgs, dirs)
    return dirs


def test_a_member_does_not_depend_on_its_neighbours(tmp_path):
    alone = train_members(tmp_path, "alone", [(1, 1.0)], "episodes=40")[0]
    crowd = train_members(tmp_path, "crowd", [(seed, 1.0 + seed) for seed in range(16) if seed != 1] + [(1, 1.0)], "episodes=40")
    # Bitwise the same metrics alone and among 15 others, whose episodes are longer or shorter.
    assert without_wall_time(metrics(alone)) == without_wall_time(metrics(crowd[-1]))
    lengths = [[int(r["length"]) for r in metrics(member)] for member in crowd]
    assert any(max(column) > column[-1] for column in zip(*lengths))  # padded past its own episodes


DQN_SHORT = ["method=delight_dqn", "method.learning_starts=100", "method.target_update_episodes=3"]


def test_a_dqn_member_does_not_depend_on_its_neighbours(tmp_path):
    # 15 episodes: learning starts after about 5 (100 env steps), the target is copied every 3.
    alone = train_members(tmp_path, "alone", [(1, 1.0)], "episodes=15", *DQN_SHORT)[0]
    crowd = train_members(tmp_path, "crowd", [(seed, 1.0 + seed) for seed in (0, 2, 3, 4, 5, 6, 7)] + [(1, 1.0)],
                          "episodes=15", *DQN_SHORT)
    rows_alone = metrics(alone)
    assert int(rows_alone[-1]["updates"]) > 0 and sum(int(r["updates"]) > 0 for r in rows_alone) >= 5
    assert without_wall_time(rows_alone) == without_wall_time(metrics(crowd[-1]))


def test_a_dqn_population_is_deterministic_and_resumes_from_its_checkpoints(tmp_path):
    full = train_members(tmp_path, "full", MEMBERS, "episodes=12", "checkpoint_every=6", *DQN_SHORT)
    again = train_members(tmp_path, "again", MEMBERS, "episodes=12", "checkpoint_every=6", *DQN_SHORT)
    train_members(tmp_path, "cut", MEMBERS, "episodes=6", "checkpoint_every=6", *DQN_SHORT)
    cut = train_members(tmp_path, "cut", MEMBERS, "episodes=12", "checkpoint_every=6", "resume=true", *DQN_SHORT)
    for a, b, c in zip(full, again, cut):
        assert without_wall_time(metrics(a)) == without_wall_time(metrics(b)) == without_wall_time(metrics(c))
    assert int(metrics(full[0])[5]["updates"]) > 0  # the cut falls after learning started


def test_same_population_same_metrics(tmp_path):
    first = train_members(tmp_path, "a", MEMBERS, "episodes=25")
    second = train_members(tmp_path, "b", MEMBERS, "episodes=25")
    for a, b in zip(first, second):
        assert without_wall_time(metrics(a)) == without_wall_time(metrics(b))
    assert len({tuple(r["length"] for r in metrics(d)) for d in first}) == 3  # the members differ


def test_a_population_continued_from_its_checkpoints_gives_the_uninterrupted_metrics(tmp_path):
    full = train_members(tmp_path, "full", MEMBERS, "episodes=8", "checkpoint_every=4")
    train_members(tmp_path, "cut", MEMBERS, "episodes=4", "checkpoint_every=4")
    cut = train_members(tmp_path, "cut", MEMBERS, "episodes=8", "checkpoint_every=4", "resume=true")
    for a, b in zip(full, cut):
        assert without_wall_time(metrics(a)) == without_wall_time(metrics(b))
        torch.load(b / "checkpoint.pt", weights_only=True)


@pytest.mark.slow
def test_a_population_sweep_writes_each_run_where_its_solo_job_would(tmp_path):
    args = ["-m", "seed=0,1", "eta=0.3,3", "episodes=6", "progress=false", f"hydra.sweep.dir={tmp_path}"]
    result = train_command(*args, "population.size=3", check=True)
    assert "Launching 2 jobs" in result.stdout + result.stderr  # 4 runs in groups of 3 and 1
    runs = sorted(p.parent.name for p in tmp_path.glob("*/summary.json"))
    assert runs == ["episodes=6,eta=0.3,seed=0", "episodes=6,eta=0.3,seed=1", "episodes=6,eta=3,seed=0", "episodes=6,eta=3,seed=1"]
    assert {(summary(tmp_path / r)["seed"], summary(tmp_path / r)["eta"]) for r in runs} == {(0, 0.3), (0, 3.0), (1, 0.3), (1, 3.0)}
    again = train_command(*args, "population.size=3", "resume=auto", check=True)
    assert again.stdout.count("already finished") == 4


def test_a_refused_member_does_not_stop_its_group(tmp_path):
    # What a population sweep's group job does (train.py -m seed=0,1,2 population.size=3): the
    # group's members trained together, a refused one reported after the others have trained.
    existing = tmp_path / "seed1"
    train_in_process(existing, "seed=1", "episodes=3")
    before = (existing / "metrics.csv").read_bytes()
    cfgs = [compose_config([f"seed={seed}", "episodes=5"]) for seed in (0, 1, 2)]
    with pytest.raises(ConfigError, match=f"{existing} already holds a run"):
        run_population(cfgs, [tmp_path / f"seed{seed}" for seed in (0, 1, 2)])
    assert summary(tmp_path / "seed0")["episodes"] == summary(tmp_path / "seed2")["episodes"] == 5
    assert summary(existing)["episodes"] == 3 and (existing / "metrics.csv").read_bytes() == before


def test_groups_are_planned_by_key_and_size_the_costliest_first():
    from torchrl_delight.study.population import plan_groups

    def job(name, family, episodes, env_id="CartPole-v1"):
        config = {"episodes": None, "env": {"id": env_id, "episodes": episodes}, "method": {"family": family}}
        return {"name": name, "key": f"{family}/{episodes}/{env_id}", "config": config}

    jobs = [job(f"pg{i}", "pg", 100) for i in range(5)] + [job(f"dqn{i}", "dqn", 100) for i in range(2)]
    jobs += [job(f"long{i}", "pg", 100, "Acrobot-v1") for i in range(2)]  # 500 steps an episode, CartPole's 500 too
    groups = [[j["name"] for j in group] for group in plan_groups(jobs, size=3)]
    assert groups == [["dqn0", "dqn1"], ["pg0", "pg1", "pg2"], ["pg3", "pg4"], ["long0", "long1"]]
    # Enough groups for 4 workers: none is split.
    assert [[j["name"] for j in group] for group in plan_groups(jobs, size=3, workers=4)] == groups
    # Fewer groups than workers: the largest are halved until each worker has one.
    sixteen = [job(f"pg{i}", "pg", 100) for i in range(16)]
    halves = [[j["name"] for j in group] for group in plan_groups(sixteen, size=16, workers=2)]
    assert halves == [[f"pg{i}" for i in range(8)], [f"pg{i}" for i in range(8, 16)]]
    assert [len(g) for g in plan_groups(sixteen, size=16, workers=3)] == [8, 4, 4]
    assert [len(g) for g in plan_groups(sixteen[:2], size=16, workers=8)] == [1, 1]


def test_an_arms_seeds_are_grouped_together():
    from torchrl_delight.study.population import plan_groups

    def job(seed, eta):
        config = {"seed": seed, "eta": eta, "episodes": 10, "env": {"id": "CartPole-v1"}, "method": {"name": "dpg", "family": "pg"}}
        return {"name": f"eta{eta}-seed{seed}", "key": "pg", "config": config}

    seed_major = [job(seed, eta) for seed in range(3) for eta in (10.0, 0.1)]
    groups = [[j["name"] for j in group] for group in plan_groups(seed_major, size=3)]
    assert groups == [["eta0.1-seed0", "eta0.1-seed1", "eta0.1-seed2"], ["eta10.0-seed0", "eta10.0-seed1", "eta10.0-seed2"]]


def test_a_sweep_spreads_its_groups_over_the_joblib_workers():
    from omegaconf import OmegaConf

    from torchrl_delight.study.population import launcher_workers

    joblib = "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"
    assert launcher_workers(OmegaConf.create({"_target_": joblib, "n_jobs": 2})) == 2
    assert launcher_workers(OmegaConf.create({"_target_": joblib, "n_jobs": -1})) == os.cpu_count()
    assert launcher_workers(OmegaConf.create({"_target_": "hydra._internal.core_plugins.basic_launcher.BasicLauncher"})) == 1


def test_runs_that_cannot_share_a_process_are_keyed_apart_and_each_group_trains(tmp_path):
    from torchrl_delight.study.population import group_key, plan_groups

    jobs = []
    for method in ("dpg", "reinforce", "dqn"):
        for seed in (0, 1):
            cfg = compose_config([f"method={method}", f"seed={seed}", "episodes=3"])
            jobs.append({"name": f"{method}{seed}", "key": group_key(cfg), "config": OmegaConf.to_container(cfg), "cfg": cfg})
    groups = plan_groups(jobs, size=4)
    # Gated and ungated PG together, DQN apart (the costliest, a gradient step per env step, first).
    assert [sorted(j["name"] for j in group) for group in groups] == [["dqn0", "dqn1"], ["dpg0", "dpg1", "reinforce0", "reinforce1"]]
    for group in groups:  # each group is one population, as its job trains it
        summaries = run_population([j["cfg"] for j in group], [tmp_path / j["name"] for j in group])
        assert [s["method"] for s in summaries] == [j["config"]["method"]["name"] for j in group]
        assert all(s["episodes"] == 3 for s in summaries)


@pytest.mark.slow
def test_runs_that_cannot_share_a_process_go_to_different_groups(tmp_path):
    result = train_command(
        "-m", "method=dpg,reinforce,dqn", "seed=0,1", "episodes=3", "progress=false", "population.size=4",
        f"hydra.sweep.dir={tmp_path}", check=True,
    )
    assert "Launching 2 jobs" in result.stdout + result.stderr  # gated and ungated PG together, DQN apart
    methods = sorted(summary(p.parent)["method"] for p in tmp_path.glob("*/summary.json"))
    assert methods == ["dpg", "dpg", "dqn", "dqn", "reinforce", "reinforce"]


@pytest.mark.parametrize("argv, message", [
    (["-m", "seed=0,1", "population.size=0"], "population.size=0 is not allowed: must be a positive integer"),
    (["-m", "seed=0,1", "population.size=2", "collector=torchrl"], "collector=torchrl is not allowed with population.size=2"),
    (["-m", "seed=0,1", "population.size=2", "method=dqn", "buffer.prioritized=true"],
     "buffer.prioritized=true is not allowed with population.size=2"),
])
def test_bad_population_options_are_refused_in_one_line(argv, message):
    with pytest.raises(ConfigError, match=message):
        check_command_line(argv, CONFIG_DIR)


def test_a_population_and_its_solo_runs_are_the_same_algorithm_at_the_start():
    # Before any update, a member's first episode is its solo run's first episode.
    loss, _, collector = population(MEMBERS)
    batch, stats = collector.collect([1] * 3)
    for k, member in enumerate(MEMBERS):
        _, _, solo_collector = population([member])
        solo_batch, solo_stats = solo_collector.collect([1])
        assert stats[k] == solo_stats[0]
        length = stats[k][0].length
        assert torch.equal(batch[k, :length]["action"], solo_batch[0, :length]["action"])
    assert copy.deepcopy(loss).group_dims == 1


def test_a_run_another_live_process_is_training_is_refused_and_left_alone(tmp_path):
    from torchrl_delight.study.runlog import LOCK_FILE

    held, stale = tmp_path / "held", tmp_path / "stale"
    for run_dir, pid in ((held, os.getppid()), (stale, 2**22 + 12345)):  # a live process; a pid no process has
        run_dir.mkdir()
        (run_dir / LOCK_FILE).write_text(f"{pid}\n")
    cfgs = [compose_config(["seed=0", "episodes=3"]), compose_config(["seed=1", "episodes=3"])]
    with pytest.raises(ConfigError, match=f"{held} is being trained by process {os.getppid()}"):
        run_population(cfgs, [held, stale])
    assert sorted(p.name for p in held.iterdir()) == [LOCK_FILE]  # untouched
    assert summary(stale)["episodes"] == 3 and not (stale / LOCK_FILE).exists()  # a dead process's lock is taken over

"""Continuous actions: the tanh-Gaussian actor through the loss, the collector and train.py."""

from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from torchrl_delight import DelightReinforceLoss
from torchrl_delight.study.app import run_population
from torchrl_delight.study.collectors import FastEpisodeCollector, TanhNormalActions
from torchrl_delight.study.collectors.episodes import MemberDraws, padded_horizon
from torchrl_delight.study.config import surprisal_clip
from torchrl_delight.study.envs import describe
from torchrl_delight.study.modules import LOC_BOUND, acting_policy, logits_module, make_critic, make_gaussian_actor
from training import compose_config, metrics, pendulum_random_return, train_in_process, without_wall_time

PENDULUM = describe("Pendulum-v1")


def gaussian_actor(seeds=(0,)):
    return make_gaussian_actor(PENDULUM["observation_size"], PENDULUM["action_low"], PENDULUM["action_high"], 16, list(seeds))


def narrow_policy_batch(actor, n=8):
    """One member's steps under a narrow policy (std 0.011): actions at its mean have a
    density far above 1 (``l < -2``), those a few standard deviations off a small one."""
    torch.manual_seed(0)
    with torch.no_grad():
        actor.module[0].module[1].module.log_scale.fill_(-4.5)
    batch = TensorDict({
        "observation": torch.randn(1, n, 3),
        "advantage": torch.linspace(-2.0, 2.0, n).reshape(1, n, 1),
        "value_target": torch.randn(1, n, 1),
        "next": {"observation": torch.randn(1, n, 3), "reward": torch.randn(1, n, 1),
                 "done": torch.zeros(1, n, 1, dtype=torch.bool), "terminated": torch.zeros(1, n, 1, dtype=torch.bool)},
    }, [1, n])
    with torch.no_grad():
        mean = 2.0 * actor.module[0](batch.clone())["loc"].tanh()
    offsets = torch.tensor([0.0, 0.0, 0.0, 0.0, 0.02, -0.02, 0.1, -0.1])[:n].reshape(1, n, 1)
    batch["action"] = (mean + offsets).clamp(-1.999, 1.999)
    return batch


def test_the_gate_sees_clipped_surprisals_of_densities_above_one():
    actor = gaussian_actor()
    loss = DelightReinforceLoss(actor, make_critic(3, 16, [0]), eta=1.0, surprisal_clip=2.0, group_dims=1)
    batch = narrow_policy_batch(actor)
    log_prob = actor.get_dist(batch.clone()).log_prob(batch["action"]).detach().reshape(1, -1, 1)
    raw = -log_prob
    assert (raw < -2.0).sum() >= 4 and (raw > 2.0).any()  # densities far above 1 clipped, and rare actions too
    out = loss(batch)
    advantage = batch["advantage"]
    weight = torch.sigmoid(advantage * raw.clamp(-2.0, 2.0))
    assert out["gate_mean"].item() == pytest.approx(weight.mean().item(), rel=1e-5)
    assert out["loss_actor"].item() == pytest.approx((-weight * advantage * log_prob).mean().item(), rel=1e-5)
    assert out["surprisal_mean"].item() == pytest.approx(raw.clamp(-2.0, 2.0).mean().item(), rel=1e-5)
    assert out["surprisal_negative_fraction"].item() == pytest.approx((raw < 0).float().mean().item())
    assert out["surprisal_clipped_fraction"].item() == pytest.approx((raw.abs() > 2.0).float().mean().item())
    unclipped = DelightReinforceLoss(actor, make_critic(3, 16, [0]), eta=1.0, group_dims=1)(batch.clone())
    assert unclipped["surprisal_clipped_fraction"].item() == 0.0
    assert unclipped["gate_mean"].item() != pytest.approx(out["gate_mean"].item())
    (out["loss_actor"] + out["loss_value"]).sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in actor.parameters())


def test_surprisal_clip_auto_is_ten_on_continuous_tasks_and_off_on_discrete_ones():
    cfg = compose_config(["env=pendulum"])
    assert cfg.method.surprisal_clip == "auto" and surprisal_clip(cfg.method, PENDULUM) == 10.0
    assert surprisal_clip(cfg.method, describe("CartPole-v1")) is None
    assert surprisal_clip(compose_config(["method.surprisal_clip=3"]).method, PENDULUM) == 3.0
    assert surprisal_clip(compose_config(["method.surprisal_clip=null"]).method, PENDULUM) is None


def test_normal_draws_in_blocks_are_each_members_own_stream():
    draws = MemberDraws([5, 6], block=4, kind="normal")
    taken = np.concatenate([draws.take(np.array([0, 0, 0, 1]), 3) for _ in range(3)])
    mine = taken.reshape(3, 4)[:, :3].reshape(-1)
    np.testing.assert_array_equal(mine, np.random.default_rng(5).standard_normal(9).astype(np.float32))


def collect(seeds, episodes=1, actor=None):
    actor = gaussian_actor(seeds) if actor is None else actor
    collector = FastEpisodeCollector(
        "Pendulum-v1", acting_policy(actor), list(seeds), actions=TanhNormalActions(PENDULUM["action_low"], PENDULUM["action_high"])
    )
    return actor, [collector.collect([1] * len(seeds))[0] for _ in range(episodes)]


def test_collected_actions_are_within_the_bounds_and_scored_by_the_actor():
    actor, (batch,) = collect([0, 1])
    mask = batch["collector", "mask"]
    assert batch["action"].shape == (2, padded_horizon(200), 1) and batch["action"].dtype == torch.float32
    assert mask.sum(-1).tolist() == [200, 200]
    action = batch["action"][mask]
    assert (action.abs() < 2.0).all() and action.std() > 0.3
    log_prob = actor.get_dist(batch.clone()).log_prob(batch["action"])[mask]
    assert torch.isfinite(log_prob).all()


def test_a_mean_past_tanhs_float32_saturation_is_bounded_so_collected_actions_keep_their_log_probs():
    actor = gaussian_actor()
    with torch.no_grad():
        logits_module(actor).bias2.fill_(30.0)  # float32's tanh is exactly 1 from about 8.7 on
    _, (batch,) = collect([0], actor=actor)
    loc = actor.module[0](batch.clone())["loc"]
    assert loc.max() <= LOC_BOUND and loc.min() > LOC_BOUND - 0.01
    # Unbounded, every action would be the clamp and be scored about 21 scales out (log pi ~ -230).
    log_prob = actor.get_dist(batch.clone()).log_prob(batch["action"])
    assert (log_prob > -20.0).all()


def test_a_members_episodes_do_not_depend_on_its_neighbours():
    _, together = collect([0, 1, 2], episodes=2)
    _, alone = collect([1], episodes=2)
    for mixed, solo in zip(together, alone):
        torch.testing.assert_close(mixed["action"][1], solo["action"][0])
        torch.testing.assert_close(mixed["next", "reward"][1], solo["next", "reward"][0])


def test_a_pendulum_run_logs_the_surprisal_diagnostics(tmp_path):
    result = train_in_process(tmp_path / "auto", "env=pendulum", "episodes=3")
    assert result["episodes"] == 3 and result["env_steps"] == 600
    assert all(0.0 <= float(r["surprisal_negative_fraction"]) <= 1.0 for r in metrics(tmp_path / "auto"))
    # A clip below a unit-scale Gaussian's typical surprisal (about 1.3) clips most terms.
    train_in_process(tmp_path / "tight", "env=pendulum", "episodes=3", "method.surprisal_clip=0.5")
    assert all(float(r["surprisal_clipped_fraction"]) > 0.5 for r in metrics(tmp_path / "tight"))
    assert all(float(r["surprisal_mean"]) <= 0.5 for r in metrics(tmp_path / "tight"))


def test_a_step_budget_stops_at_the_end_of_the_episode_that_reaches_it(tmp_path):
    result = train_in_process(tmp_path / "steps", "env=pendulum", "env_steps=1100")
    assert (result["episodes"], result["env_steps"]) == (6, 1200)
    # Whichever budget comes first: three episodes before 200,000 steps.
    result = train_in_process(tmp_path / "episodes", "env=pendulum", "episodes=3")
    assert (result["episodes"], result["env_steps"]) == (3, 600)


def train_members(tmp_path, name, seeds, *overrides):
    cfgs = [compose_config([f"seed={seed}", *overrides]) for seed in seeds]
    dirs = [Path(tmp_path) / name / f"seed={seed}" for seed in seeds]
    run_population(cfgs, dirs)
    return dirs


@pytest.mark.parametrize("method", ["dpg", "ppo", "ppo_dg"])
def test_a_continuous_member_does_not_depend_on_its_neighbours(tmp_path, method):
    # PPO's loop: two 1,024-step rollouts (the second after an update), cut mid-episode; two epochs each.
    budget = ["env=pendulum", f"method={method}", "episodes=12"] if method == "dpg" else [
        "env=pendulum", f"method={method}", "env_steps=2048", "method.rollout_steps=1024", "method.epochs=2"]
    alone = train_members(tmp_path, "alone", [1], *budget)[0]
    among = train_members(tmp_path, "crowd", [0, 2, 1], *budget)[-1]
    rows_alone = metrics(alone)
    assert len(rows_alone) > 0
    assert without_wall_time(rows_alone) == without_wall_time(metrics(among))  # bitwise


@pytest.mark.slow
@pytest.mark.parametrize("arm, overrides, margin", [
    # The gated arm at eta = 10 with standardised advantages (about +300 over random here);
    # at eta = 1 it learns Pendulum slowly (about +150 after 600 episodes, seed 0), which
    # +experiment=continuous measures.
    ("dpg", ["method=dpg", "eta=10", "method.normalize_advantage=true", "episodes=600"], 150),
    # PPO on 512-step rollouts with Adam at 1e-3, after 40 rollouts (3,200 gradient steps):
    # about +350 over random here, seed 0.
    ("ppo", ["method=ppo", "env_steps=20480", "method.rollout_steps=512", "method.lr=1e-3"], 200),
])
def test_a_short_pendulum_run_learns(tmp_path, arm, overrides, margin):
    result = train_in_process(tmp_path / arm, "env=pendulum", *overrides)
    assert result["final_mean50_return"] > pendulum_random_return() + margin

"""The actor-learner loop (trainers/actor_learner.py, trainers/actor_terms.py): its methods on one batch,
V-trace's targets, its config checks, and whole runs."""

import copy
import math

import pytest
import torch
from tensordict import TensorDict

from tests.training import compose_config, metrics, summary, train_in_process, without_wall_time
from torchrl_delight.study.actors.backends import make_actors
from torchrl_delight.study.config import ConfigError, validate
from torchrl_delight.study.envs import describe_env
from torchrl_delight.study.trainers import actor_learner
from torchrl_delight.study.trainers.actor_learner import group_advantage, injected_diagnostics, learner_losses, make_task
from torchrl_delight.study.trainers.actor_terms import delight_term, importance_term, ppo_term, vtrace_advantage
from torchrl_delight.study.trainers.losses import gae_advantages, td1_returns

METHODS = ["async_dg", "async_pg", "async_is", "async_is_uncapped", "async_ppo", "async_vtrace"]


def task_and_batch(env="cartpole", actors=2, stale=True, seed=0, overrides=()):
    """A task's learner and one batch its actors collected with the learner's first weights; with ``stale``,
    the learner's policy then moved away from the actors' (a few random steps), as after a lag."""
    cfg = compose_config([f"env={env}", "method=async_dg", f"seed={seed}", *overrides])
    torch.manual_seed(seed)
    info = describe_env(cfg.env)
    task = make_task(cfg, info)
    acting = actor_learner.acting_policy(task)
    with make_actors("inline", task.make_env, acting, actors=actors, frames_per_batch=min(task.frames_per_batch, 32),
                     seed=seed) as team:
        batch = team.collect()
    if stale:
        with torch.no_grad():
            for p in task.policy.parameters():
                p.add_(0.3 * torch.randn_like(p))
    return cfg, task, batch


def gradients(task, cfg, batch, method, version=3, eta=1.0):
    """The losses of ``method`` on ``batch`` and the gradients of the policy's and the critic's parameters."""
    # The cap low enough to bite on a batch a few random steps stale.
    cap = ["method.is_cap=1.2"] if method == "async_is" else []
    method_cfg = compose_config([f"env={cfg.env.name}", f"method={method}", *cap]).method
    for network in (task.policy, task.critic):
        if network is not None:
            network.zero_grad(set_to_none=True)
    losses = learner_losses(task, method_cfg, batch.clone(), version, float(cfg.env.gamma), eta, None)
    (losses.actor + losses.critic).backward()
    grads = lambda net: [p.grad.clone() for p in net.parameters()] if net is not None else []  # noqa: E731
    return losses, grads(task.policy), grads(task.critic)


@pytest.mark.parametrize("env", ["cartpole", "digits"])
def test_methods_differ_in_the_actor_term_only(env):
    cfg, task, batch = task_and_batch(env)
    methods = METHODS + (["async_supervised"] if env == "digits" else [])
    # eta = 100: CartPole's first advantages (returns of tens, an untrained critic) would saturate a gate at eta = 1
    # to 1 on every term, which is then the ungated twin exactly.
    results = {method: gradients(task, cfg, batch, method, eta=100.0) for method in methods}
    first_losses, first_actor, first_critic = results["async_dg"]
    for method, (losses, actor, critic) in results.items():
        assert losses.critic.item() == first_losses.critic.item(), method
        assert all(torch.equal(a, b) for a, b in zip(critic, first_critic)), method
        assert losses.diagnostics["staleness_mean"] == first_losses.diagnostics["staleness_mean"]
        assert losses.diagnostics["version_lag_mean"] == 3.0  # every transition came from version 0
    actor_grads = {method: torch.cat([g.flatten() for g in actor]) for method, (_, actor, _) in results.items()}
    for a in methods:  # a stale batch: every actor term gives its own gradient
        for b in methods:
            if a < b:
                assert not torch.allclose(actor_grads[a], actor_grads[b], rtol=1e-3, atol=0), (a, b)
    assert first_losses.diagnostics["staleness_mean"] > 0.01
    assert first_losses.diagnostics["importance_ratio_max"] > 1.2  # so that the cap bites


def test_on_policy_importance_ppo_and_the_ungated_twin_give_one_actor_gradient():
    cfg, task, batch = task_and_batch("cartpole", stale=False)
    grads = {m: torch.cat([g.flatten() for g in gradients(task, cfg, batch, m, version=0)[1]])
             for m in ("async_pg", "async_is", "async_is_uncapped", "async_ppo")}
    losses = gradients(task, cfg, batch, "async_pg", version=0)[0]
    assert losses.diagnostics["staleness_max"] < 1e-5 and losses.diagnostics["version_lag_max"] == 0
    for method in ("async_is", "async_is_uncapped", "async_ppo"):
        torch.testing.assert_close(grads[method], grads["async_pg"], rtol=1e-5, atol=1e-7)
    dg = torch.cat([g.flatten() for g in gradients(task, cfg, batch, "async_dg", version=0)[1]])
    assert not torch.allclose(dg, grads["async_pg"])  # the gate weighs terms even on-policy


def random_trajectories(rows=3, steps=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    shape = (rows, steps, 1)
    done = torch.rand(shape, generator=g) < 0.2
    terminated = done & (torch.rand(shape, generator=g) < 0.5)  # the others truncated: bootstrapped
    value = torch.randn(shape, generator=g)
    # V(s'_t) is V(s_{t+1}) within a trajectory; after its end (and past the batch), another state's.
    following = torch.cat([value[:, 1:], torch.randn(rows, 1, 1, generator=g)], 1)
    next_value = torch.where(done, torch.randn(shape, generator=g), following)
    return torch.randn(shape, generator=g), value, next_value, done, terminated


def test_vtrace_with_equal_policies_gives_td1_targets():
    reward, value, next_value, done, terminated = random_trajectories()
    log_prob = torch.randn(3, 12, 1)
    advantage, target = vtrace_advantage(log_prob, log_prob.clone(), value, next_value, reward, done, terminated, gamma=0.9)
    td1 = td1_returns(reward, next_value, done, terminated, 0.9, time_dim=-2)
    torch.testing.assert_close(target, td1)
    _, gae_target = gae_advantages(reward, value, next_value, done, terminated, torch.tensor(0.9), torch.tensor(1.0))
    torch.testing.assert_close(target, gae_target)
    # The policy gradient's advantage: r + gamma v_{t+1} - V(s), v_{t+1} TD(1)'s return where the trajectory goes on.
    following = torch.where(done, next_value, torch.cat([td1[:, 1:], next_value[:, -1:]], 1))
    torch.testing.assert_close(advantage, reward + 0.9 * (~terminated) * following - value)


def test_vtrace_weighs_by_the_stored_actions_ratio():
    """With the current policy twice as likely as the actor to take the stored action, rho = 2 is truncated to
    rho_bar; at half as likely it is 1/2: the advantage is the ratio times the TD error, on a one-step episode."""
    reward, value, next_value = torch.ones(2, 1, 1), torch.zeros(2, 1, 1), torch.zeros(2, 1, 1)
    done = torch.ones(2, 1, 1, dtype=torch.bool)
    behaviour = torch.log(torch.tensor([0.25, 0.5])).reshape(2, 1, 1)
    current = torch.log(torch.tensor([0.5, 0.25])).reshape(2, 1, 1)
    advantage, _ = vtrace_advantage(current, behaviour, value, next_value, reward, done, done, gamma=1.0, rho_bar=1.5)
    assert advantage.flatten().tolist() == [1.5, 0.5]


def test_the_learners_vtrace_scores_the_stored_action():
    cfg, task, batch = task_and_batch("cartpole")
    method = compose_config(["method=async_vtrace"]).method
    flat = batch.reshape(-1, batch.shape[-1])
    stored = task.log_prob(flat, flat.get("action")).detach()
    value = task.critic(flat.get("observation")).detach()
    next_value = task.critic(flat.get(("next", "observation"))).detach()
    expected, _ = vtrace_advantage(stored.unsqueeze(-1), flat.get("action_log_prob").unsqueeze(-1), value, next_value,
                                   flat.get(("next", "reward")), flat.get(("next", "done")), flat.get(("next", "terminated")),
                                   float(cfg.env.gamma))
    losses = learner_losses(task, method, batch.clone(), 1, float(cfg.env.gamma), 1.0, None)
    torch.testing.assert_close(losses.actor, (-expected.squeeze(-1) * stored).mean())


def test_the_terms_formulas():
    log_prob = torch.log(torch.tensor([0.5, 0.1])).requires_grad_()
    behaviour = torch.log(torch.tensor([0.25, 0.4]))
    advantage = torch.tensor([1.0, -1.0])
    torch.testing.assert_close(importance_term(log_prob, behaviour, advantage, cap=1.5), torch.tensor([-1.5, 0.25]) * log_prob)
    torch.testing.assert_close(importance_term(log_prob, behaviour, advantage), torch.tensor([-2.0, 0.25]) * log_prob)
    torch.testing.assert_close(ppo_term(log_prob, behaviour, advantage), torch.tensor([-1.2, 0.8]))  # both clipped
    loss, parts = delight_term(log_prob, advantage)
    gate = torch.sigmoid(advantage * -log_prob.detach())
    torch.testing.assert_close(parts["weight"], gate)
    torch.testing.assert_close(loss, -gate * advantage * log_prob)
    _, ungated = delight_term(log_prob, advantage, gate="none")
    assert (ungated["weight"] == 1).all()


def test_group_advantage_subtracts_each_groups_mean():
    reward = torch.tensor([1.0, 0.0, 0.0, 1.0, 1.0, 1.0]).reshape(6, 1, 1)
    group = torch.tensor([0, 0, 0, 7, 7, 3]).reshape(6, 1)
    assert group_advantage(reward, group).flatten().tolist() == pytest.approx([2 / 3, -1 / 3, -1 / 3, 0, 0, 0])
    counted = torch.tensor([True, False, True, True, False, False]).reshape(6, 1)  # the third group counts none
    assert group_advantage(reward, group, counted).flatten().tolist() == pytest.approx([0.5, -0.5, -0.5, 0, 0, 1])


def test_excluding_the_broken_answers_makes_the_loss_blind_to_them():
    """``actors.exclude_broken``: with ``both`` the broken answers' actions and rewards change nothing; with ``loss``
    their actions change nothing and their rewards still move the baseline; with ``none`` both count."""
    cfg, task, batch = task_and_batch("reverse", actors=1, stale=False, overrides=["env.kappa=1"])  # shaped: rewards vary
    broken = torch.zeros(batch.shape, dtype=torch.bool)
    broken.view(-1)[::3] = True
    batch.set("broken", broken)
    method = compose_config(["env=reverse", "method=async_pg"]).method
    other_actions, other_rewards = batch.clone(), batch.clone()
    other_actions.get("action")[broken] = 1 - other_actions.get("action")[broken]
    other_rewards.get(("next", "reward"))[broken] += 1.0

    def loss(data, exclude):
        return learner_losses(task, method, data.clone(), 1, 1.0, 1.0, None, exclude).actor.item()

    assert batch.get(("next", "reward")).std() > 0

    assert loss(other_actions, "both") == pytest.approx(loss(batch, "both"))
    assert loss(other_rewards, "both") == pytest.approx(loss(batch, "both"))
    assert loss(other_actions, "loss") == pytest.approx(loss(batch, "loss"))
    assert loss(other_rewards, "loss") != pytest.approx(loss(batch, "loss"))
    assert loss(other_actions, "none") != pytest.approx(loss(batch, "none"))
    assert loss(other_rewards, "none") != pytest.approx(loss(batch, "none"))
    assert loss(batch, "baseline") != pytest.approx(loss(batch, "none"))


def assert_refused_in_one_line(overrides, message):
    """``overrides`` (with method=async_dg unless they name a method) fail validation with one line starting ``message``."""
    overrides = ["method=async_dg", *overrides] if not any(o.startswith("method=") for o in overrides) else overrides
    with pytest.raises(ConfigError) as error:
        validate(compose_config(overrides))
    assert str(error.value).startswith(message) and "\n" not in str(error.value)


@pytest.mark.parametrize("overrides, message", [
    (["actors.lag=-1"], "actors.lag=-1 is not allowed: must be an integer >= 0"),
    (["actors.lag_mode=sometimes"], "actors.lag_mode='sometimes' is not allowed: choose one of fixed, uniform"),
    (["actors.buggy=1.5"], "actors.buggy=1.5 is not allowed: must be a number in [0, 1]"),
    (["actors.reward_noise=-0.1"], "actors.reward_noise=-0.1 is not allowed: must be a number in [0, 1]"),
    (["actors.discovery=0.1"], "actors.discovery=0.1 is not allowed on env.id='CartPole-v1'"),
    (["actors.landmines=0.1"], "actors.landmines=0.1 is not allowed on env.id='CartPole-v1'"),
    (["env=digits", "actors.landmines=2"], "actors.landmines=2 is not allowed: must be a number in [0, 1]"),
    (["env=digits", "actors.landmines=0.1", "actors.injected_prob=0"], "actors.injected_prob=0 is not allowed: must be null"),
    (["env=digits", "actors.landmines=0.1", "actors.injected_prob=1.5"], "actors.injected_prob=1.5 is not allowed: must be null"),
    (["env=digits", "actors.injected_prob=1.0"], "actors.injected_prob=1.0 is not allowed without injected answers"),
    (["actors.bits=0"], "actors.bits=0 is not allowed: must be null (full precision) or an integer from 1 to 16"),
    (["env=reverse", "actors.exclude_broken=all"], "actors.exclude_broken='all' is not allowed: choose one of none, baseline"),
    (["env=reverse", "actors.exclude_broken=loss"], "actors.exclude_broken='loss' is not allowed without broken answers"),
    (["env=digits", "actors.landmines=0.1", "actors.exclude_broken=baseline"],
     "actors.exclude_broken='baseline' is not allowed on env.id='digits'"),
    (["method=dpg", "actors.exclude_broken=loss"], "actors.exclude_broken='loss' is not allowed with method=dpg"),
    (["actors.backend=mpi"], "actors.backend='mpi' is not allowed: choose one of inline, process, ray"),
    (["actors.n=0"], "actors.n=0 is not allowed: must be a positive integer"),
    (["actors.asynchronous=true"], "actors.asynchronous=true is not allowed with actors.backend=inline"),
    (["episodes=5"], "episodes=5 is not allowed with method=async_dg"),
    (["updates=0"], "updates=0 is not allowed: must be a positive integer"),
    (["method=async_supervised"], "method=async_supervised is not allowed on env.id='CartPole-v1'"),
    (["method=async_vtrace", "env=reverse"], "method=async_vtrace is not allowed on env.id='reverse'"),
    (["method.is_cap=0"], "method.is_cap=0 is not allowed: must be a finite positive number"),
    (["method=dpg", "actors.lag=3"], "actors.lag=3 is not allowed with method=dpg"),
    (["method=dpg", "updates=3"], "updates=3 is not allowed with method=dpg"),
    (["method=ppo", "actors.backend=ray"], "actors.backend='ray' is not allowed with method=ppo"),
])
def test_bad_actor_learner_settings_are_refused_in_one_line(overrides, message):
    assert_refused_in_one_line(overrides, message)


@pytest.mark.parametrize("overrides", [
    ["env=digits", "method=async_supervised"], ["env=reverse", "method=async_dg", "actors.discovery=0.01", "actors.landmines=0.1"],
    ["env=digits", "method=async_ppo", "actors.landmines=0.1", "actors.injected_prob=1.0"],
    ["env=digits", "method=async_dg", "actors.buggy=0.1", "actors.exclude_broken=loss"],
    ["env=reverse", "method=async_pg", "actors.landmines=0.1", "actors.exclude_broken=both"],
    ["env=cartpole", "method=async_vtrace", "actors.lag=100", "actors.lag_mode=uniform", "actors.bits=8"],
    ["env=dmc_cheetah_run", "method=async_ppo"], ["env=lunarlander", "method=async_is_uncapped"],
])
def test_the_loops_configs_pass(overrides):
    validate(compose_config(overrides))


def test_a_run_logs_lag_and_staleness_per_update_and_gives_the_same_metrics_again(tmp_path):
    args = ["env=digits", "method=async_is", "updates=12", "actors.n=2", "actors.lag=4", "actors.buggy=0.3",
            "actors.reward_noise=0.2", "actors.bits=6", "method.eval_every=6"]
    train_in_process(tmp_path / "a", *args)
    rows = metrics(tmp_path / "a")
    assert [int(r["episode"]) for r in rows] == list(range(1, 13))
    lag = [float(r["version_lag_mean"]) for r in rows]
    assert lag == [min(u, 4) for u in range(12)]  # the weights of 4 updates ago, the initial ones before
    assert all(float(r["version_lag_max"]) == v for r, v in zip(rows, lag))
    # At 6 bits the actors' policy differs from the learner's even at lag 0; the lag adds to it.
    assert 0 < float(rows[0]["staleness_mean"]) < float(rows[-1]["staleness_mean"])
    assert [math.isnan(float(r["greedy_error"])) for r in rows] == [u % 6 != 0 for u in range(1, 13)]
    assert 0 < sum(float(r["broken_fraction"]) for r in rows) < 12
    assert {float(r["broken_fraction"]) for r in rows} <= {0.0, 0.5, 1.0}  # two actors' batches, each whole or broken
    assert all(0.1 < float(r["noised_fraction"]) < 0.3 for r in rows)
    assert int(rows[-1]["env_steps"]) == 12 * 2 * 100
    train_in_process(tmp_path / "b", *args)
    assert without_wall_time(metrics(tmp_path / "b")) == without_wall_time(rows)


def test_uniform_lag_stays_within_its_bound(tmp_path):
    train_in_process(tmp_path, "env=digits", "method=async_dg", "updates=20", "actors.n=3", "actors.lag=5",
                     "actors.lag_mode=uniform")
    rows = metrics(tmp_path)
    maxima = [float(r["version_lag_max"]) for r in rows]
    means = [float(r["version_lag_mean"]) for r in rows]
    assert all(m <= min(u, 5) for m, u in zip(maxima, range(20)))
    assert any(mean != maximum for mean, maximum in zip(means[6:], maxima[6:]))  # actors drew different lags


@pytest.mark.slow  # 300 updates (4.6 s on a loaded machine)
def test_digits_dg_learns(tmp_path):
    """A short digits run of the delight gate: the held-out greedy error far below a random policy's 90%."""
    train_in_process(tmp_path, "env=digits", "method=async_dg", "updates=300", "method.eval_every=300")
    error = float(metrics(tmp_path)[-1]["greedy_error"])
    assert error < 0.25, error  # about 0.07 with this seed
    assert summary(tmp_path)["episodes"] == 300


def test_the_gated_method_and_its_twin_differ_in_gate_only():
    a, b = compose_config(["method=async_dg"]).method, compose_config(["method=async_pg"]).method
    assert {k for k in set(a) | set(b) if a.get(k) != b.get(k)} == {"name", "gate"}


def test_a_sweep_of_actor_learner_runs_groups_none_together():
    from torchrl_delight.study.population import group_key

    a = compose_config(["method=async_dg", "seed=0"])
    b = compose_config(["method=async_dg", "seed=1"])
    assert group_key(a) != group_key(b)
    c = compose_config(["method=dpg", "seed=0"])
    d = compose_config(["method=dpg", "seed=1"])
    assert group_key(c) == group_key(d)  # the population families still share


def killed_and_resumed(tmp_path, monkeypatch, args, killed_at=14):
    """``args`` trained whole, and trained again but killed at update ``killed_at`` (after its checkpoint at
    update 10) and resumed: the two runs' metrics."""
    train_in_process(tmp_path / "full", *args)
    real, calls = actor_learner.learner_losses, []

    def dies(*a, **k):
        calls.append(1)
        if len(calls) == killed_at:
            raise KeyboardInterrupt  # killed mid-run
        return real(*a, **k)

    monkeypatch.setattr(actor_learner, "learner_losses", dies)
    with pytest.raises(KeyboardInterrupt):
        train_in_process(tmp_path / "cut", *args)
    monkeypatch.setattr(actor_learner, "learner_losses", real)
    assert len(metrics(tmp_path / "cut")) == killed_at - 1
    train_in_process(tmp_path / "cut", *args, "resume=true")
    return metrics(tmp_path / "full"), metrics(tmp_path / "cut")


def test_landmines_hit_single_answers_at_their_rate(tmp_path):
    train_in_process(tmp_path, "env=digits", "method=async_pg", "updates=10", "actors.landmines=0.2")
    broken = [float(r["broken_fraction"]) for r in metrics(tmp_path)]
    assert all(0 < b < 1 for b in broken), broken  # single answers, not whole batches
    assert abs(sum(broken) / len(broken) - 0.2) < 0.05


@pytest.mark.parametrize("tokens", [0, 3])
def test_injected_diagnostics_average_over_the_injected_terms_alone(tokens):
    torch.manual_seed(0)
    shape = (4, 5, tokens) if tokens else (4, 5)
    advantage, weight = torch.randn(shape), torch.rand(shape)
    broken = torch.zeros(4, 5, dtype=torch.bool)
    broken[1, 2] = broken[3, 0] = True
    flat = TensorDict({"broken": broken, "discovered": torch.zeros(4, 5, dtype=torch.bool)}, batch_size=[4, 5])
    out = injected_diagnostics(flat, advantage, weight)
    picked = [(1, 2), (3, 0)]
    assert out["advantage_mean_broken"] == pytest.approx(torch.stack([advantage[i] for i in picked]).mean().item())
    assert out["gate_mean_broken"] == pytest.approx(torch.stack([weight[i] for i in picked]).mean().item())
    pushes = torch.stack([weight[i] * advantage[i] for i in picked])
    assert out["push_toward_mean_broken"] == pytest.approx(pushes.clamp_min(0).mean().item())
    assert out["push_away_mean_broken"] == pytest.approx((-pushes).clamp_min(0).mean().item())
    assert out["push_toward_mean_broken"] - out["push_away_mean_broken"] == pytest.approx(pushes.mean().item())
    assert all(math.isnan(out[f"{stat}_mean_discovered"]) for stat in ("advantage", "gate", "push_toward", "push_away"))
    ungated = injected_diagnostics(flat.exclude("discovered"), advantage, None)
    assert set(ungated) == {"advantage_mean_broken", "advantage_mean_discovered"}
    assert math.isnan(ungated["advantage_mean_discovered"])  # the batch has no such flag


def test_a_landmine_run_logs_the_gate_on_the_landmines(tmp_path):
    """The gate's weight on the injected terms alone, beside the batch's: what the report reads to say whether the
    gate keeps or drops a friction's samples."""
    train_in_process(tmp_path / "dg", "env=digits", "method=async_dg", "updates=10", "actors.landmines=0.2")
    train_in_process(tmp_path / "is", "env=digits", "method=async_is", "updates=10", "actors.landmines=0.2")
    rows = metrics(tmp_path / "dg")
    on_landmines = [float(r["gate_mean_broken"]) for r in rows]
    assert all(0 < w < 1 for w in on_landmines) and on_landmines != [float(r["gate_mean"]) for r in rows]
    late = summary(tmp_path / "dg")["late"]
    assert {"gate_mean_broken", "advantage_mean_broken"} <= set(late) and "gate_mean_discovered" not in late
    ungated = summary(tmp_path / "is")["late"]  # no gate: the landmines' advantage alone
    assert "gate_mean_broken" not in ungated and "advantage_mean_broken" in ungated


def test_a_learner_told_of_the_landmines_takes_no_term_from_them(tmp_path):
    """actors.exclude_broken=loss reaches the learner: the landmines' advantage, logged per update, is 0, where a
    learner not told of them gives them their reward less the group's mean."""
    common = ["env=reverse", "env.length=4", "env.kappa=1", "method=async_pg", "updates=3", "actors.landmines=0.3"]
    train_in_process(tmp_path / "told", *common, "actors.exclude_broken=loss")
    train_in_process(tmp_path / "not", *common)
    told, untold = ([float(r["advantage_mean_broken"]) for r in metrics(tmp_path / name)] for name in ("told", "not"))
    assert told == [0.0] * 3 and any(a != 0 for a in untold)


def test_injected_answers_recorded_at_probability_one_are_stale_to_the_learner(tmp_path):
    """egg's convention: a landmine recorded with probability 1 is far from what the learner's policy gives it
    (log 1 against about log 1/10 on digits), where the policy's own log-probability leaves no staleness at lag 0."""
    common = ["env=digits", "method=async_is", "updates=5", "actors.landmines=0.2"]
    train_in_process(tmp_path / "policy", *common)
    train_in_process(tmp_path / "fixed", *common, "actors.injected_prob=1.0")
    assert max(float(r["staleness_max"]) for r in metrics(tmp_path / "policy")) < 1e-4
    assert min(float(r["staleness_max"]) for r in metrics(tmp_path / "fixed")) > 1.0


FRICTIONS = ["updates=20", "checkpoint_every=10", "actors.n=2", "actors.lag=3", "actors.lag_mode=uniform",
             "actors.buggy=0.2", "actors.reward_noise=0.1", "method.eval_every=5"]


@pytest.mark.parametrize("task", [["env=digits", "actors.landmines=0.1"], pytest.param(["env=reverse", "env.length=4", "actors.discovery=0.1", "actors.landmines=0.1"],
                                                                marks=pytest.mark.slow)])  # the transformer: 5 s loaded
def test_kill_and_resume_gives_the_uninterrupted_metrics(tmp_path, monkeypatch, task):
    """On the one-step tasks a resumed run is the uninterrupted one: the learner's state is in the checkpoint, and
    the actors, made afresh, draw each batch from seeds indexed by the update and pushed with the weights."""
    full, cut = killed_and_resumed(tmp_path, monkeypatch, [*task, "method=async_dg", *FRICTIONS])
    assert without_wall_time(cut) == without_wall_time(full)


@pytest.mark.slow  # three CartPole runs with two actors (3.7 s on a loaded machine)
def test_a_resumed_control_run_continues_the_learner_and_its_frictions(tmp_path, monkeypatch):
    """On a control task the actors start new episodes on resume (those in progress are dropped); what the learner
    holds resumes exactly: the version, the weight history and its lag draws, the breakage and noise streams."""
    full, cut = killed_and_resumed(tmp_path, monkeypatch, ["env=cartpole", "env.rollout_steps=16", "method=async_ppo",
                                                          *FRICTIONS])
    learner_side = ["episode", "env_steps", "version_lag_mean", "version_lag_max", "broken_fraction", "noised_fraction"]
    assert [{k: r[k] for k in learner_side} for r in cut] == [{k: r[k] for k in learner_side} for r in full]
    assert without_wall_time(cut[:10]) == without_wall_time(full[:10])
    assert without_wall_time(cut[10:]) != without_wall_time(full[10:])  # the actors' episodes began afresh


@pytest.mark.slow  # a python train.py process (its start-up), 600 updates
def test_the_readme_command_trains(tmp_path):
    """``python train.py env=digits method=async_dg actors.lag=100`` (the README's), on a shorter budget: it learns
    on weights 100 updates old."""
    from tests.training import train_command

    result = train_command("env=digits", "method=async_dg", "actors.lag=100", "updates=600", "method.eval_every=300",
                           "progress=false", f"hydra.run.dir={tmp_path}", check=True)
    assert "results in" in result.stdout
    rows = metrics(tmp_path)
    assert float(rows[-1]["version_lag_mean"]) == 100
    assert float(rows[-1]["greedy_error"]) < 0.5, rows[-1]["greedy_error"]


def test_episode_returns_follow_each_actor_across_batches():
    episodes = actor_learner.Episodes(actors=2)
    ones = torch.ones(1, 3)
    no_end, end_last = torch.zeros(1, 3, dtype=torch.bool), torch.tensor([[False, False, True]])
    # Asynchronous batches: actor 1, then actor 0, then actor 1 again, whose episode ends there.
    assert episodes.update(ones, no_end, torch.tensor([1]), 1) == []
    assert episodes.update(2 * ones, end_last, torch.tensor([0]), 1) == [6.0]
    assert episodes.update(ones, end_last, torch.tensor([1]), 1) == [6.0]


@pytest.mark.slow  # two spawned worker processes
def test_the_loop_on_process_actors_gives_the_inline_metrics(tmp_path):
    args = ["env=digits", "method=async_dg", "actors.n=2", "actors.lag=3", "actors.buggy=0.2", "actors.reward_noise=0.1",
            "updates=15"]
    train_in_process(tmp_path / "inline", *args)
    train_in_process(tmp_path / "process", *args, "actors.backend=process")
    assert without_wall_time(metrics(tmp_path / "process")) == without_wall_time(metrics(tmp_path / "inline"))


def test_an_actors_env_made_at_update_v_draws_what_the_runs_env_drew_there():
    whole = actor_learner.make_own_task_env("digits", batch=5)
    whole.set_seed(5)
    draws = [whole.reset()["label"] for _ in range(4)]
    assert not torch.equal(draws[1], draws[2])
    later = actor_learner.make_own_task_env("digits", first_reset=2, batch=5)
    later.set_seed(5)
    assert torch.equal(later.reset()["label"], draws[2]) and torch.equal(later.reset()["label"], draws[3])


@pytest.mark.slow  # 150 updates of the reversal transformer
def test_reversal_dg_learns_through_the_frictions(tmp_path):
    """Token reversal at H = 4, M = 2 on actors 3 updates stale, a tenth of batches broken, rare discoveries:
    the greedy exact-match error over all 16 prompts falls from near 1 to well below."""
    train_in_process(tmp_path, "env=reverse", "env.length=4", "method=async_dg", "updates=150", "method.eval_every=150",
                     "actors.lag=3", "actors.buggy=0.1", "actors.discovery=0.05")
    error = float(metrics(tmp_path)[-1]["greedy_error"])
    assert error < 0.25, error


def kondo_method(env, **options):
    overrides = [f"env={env}", "method=async_dg", "method.gate=kondo", *(f"method.{k}={v}" for k, v in options.items())]
    return compose_config(overrides).method


@pytest.mark.parametrize("env", ["digits", "cartpole"])
def test_the_kondo_term_is_the_hard_gates_restricted_to_the_kept_steps(env):
    cfg, task, batch = task_and_batch(env)
    flat = batch.reshape(-1, batch.shape[-1])
    with torch.no_grad():  # the kept set by hand: the top quarter of the batch's steps by delight
        hard = learner_losses(task, compose_config([f"env={env}", "method=async_dg", "method.gate=hard"]).method,
                              batch.clone(), 3, float(cfg.env.gamma), 1.0, None)
        log_prob = task.log_prob(flat, flat.get("action"))
    kondo = learner_losses(task, kondo_method(env, keep_fraction=0.25), batch.clone(), 3, float(cfg.env.gamma), 1.0, None)
    task.policy.zero_grad(set_to_none=True)
    kondo.actor.backward()
    ours = [p.grad.clone() for p in task.policy.parameters()]
    # The hard gate at a price just below the kept set's least delight keeps the same steps.
    advantage = learner_advantage(task, cfg, batch)
    chi = (-advantage * log_prob).reshape(-1)
    count = round(0.25 * chi.numel())
    cut = chi.sort(descending=True).values[count - 1 : count + 1].mean().item()
    price = learner_losses(task, kondo_method(env, price=cut), batch.clone(), 3, float(cfg.env.gamma), 1.0, None)
    keep = chi > cut
    by_hand = -(keep * advantage.reshape(-1) * task.log_prob(flat, flat.get("action")).reshape(-1)).sum() / chi.numel()
    task.policy.zero_grad(set_to_none=True)
    by_hand.backward()
    theirs = [p.grad.clone() for p in task.policy.parameters()]
    torch.testing.assert_close(kondo.actor, by_hand.detach())
    torch.testing.assert_close(price.actor, by_hand.detach())
    for a, b in zip(ours, theirs):
        torch.testing.assert_close(a, b)
    assert kondo.diagnostics["backward_fraction"] == pytest.approx(count / chi.numel())
    assert kondo.diagnostics["gate_kept_fraction"] == pytest.approx(count / chi.numel())
    assert hard.diagnostics["backward_fraction"] == 1.0
    assert kondo.critic.item() == hard.critic.item()  # the critic's loss: the whole batch's


def learner_advantage(task, cfg, batch):
    """The learner's GAE advantage of ``batch``'s steps, as the loop computes it ([N, T])."""
    flat = batch.reshape(-1, batch.shape[-1])
    with torch.no_grad():
        value = task.critic(flat.get("observation"))
        next_value = task.critic(flat.get(("next", "observation")))
    advantage, _ = gae_advantages(flat.get(("next", "reward")), value, next_value, flat.get(("next", "done")),
                                  flat.get(("next", "terminated")), torch.tensor(float(cfg.env.gamma)),
                                  torch.tensor(float(cfg.method.gae_lambda)))
    return advantage.squeeze(-1)


def test_the_kondo_terms_gradient_pass_runs_on_the_kept_steps_only():
    cfg, task, batch = task_and_batch("digits")
    calls = []
    network = task.policy.module[0].module
    handle = network.register_forward_hook(
        lambda module, inputs, output: calls.append((inputs[0].shape[0], torch.is_grad_enabled())))
    try:
        losses = learner_losses(task, kondo_method("digits", keep_fraction=0.1), batch.clone(), 3, 1.0, 1.0, None)
    finally:
        handle.remove()
    steps = batch.numel()
    assert calls == [(steps, False), (round(0.1 * steps), True)]  # scoring every step, then the top tenth's pass
    losses.actor.backward()
    assert all(p.grad is not None and p.grad.any() for p in task.policy.parameters())


@pytest.mark.parametrize("overrides, message", [
    (["method.gate=kondo"], "method.gate='kondo' needs method.keep_fraction"),
    (["method.gate=kondo", "method.keep_fraction=0"], "method.keep_fraction must be None or a number in (0, 1], got 0"),
    (["method.gate=kondo", "method.keep_fraction=0.1", "method.price=0"],
     "method.keep_fraction=0.1 is not allowed with method.price=0: give one"),
    (["method.keep_fraction=0.1"], "method.keep_fraction=0.1 is not allowed with method.gate='sigmoid'"),
    (["method.gate=kondo", "method.price=0", "method.stochastic=true"], "method.stochastic=True is not allowed"),
    (["method.gate=kondo", "method.price=0", "method.threshold=1"], "method.threshold=1 is not allowed with method.gate='kondo'"),
    (["method=async_is", "method.gate=kondo", "method.price=0"], "method.gate='kondo' is not allowed with method=async_is"),
    (["env=reverse", "method.gate=kondo", "method.price=0"], "method.gate='kondo' is not allowed on env.id='reverse'"),
    (["method=dpg", "method.gate=kondo"], "method.gate='kondo' is not allowed with method=dpg"),
    (["method=ppo_dg", "method.gate=kondo"], "method.gate='kondo' needs method.keep_fraction"),
])
def test_bad_kondo_settings_are_refused_in_one_line(overrides, message):
    assert_refused_in_one_line(overrides, message)


def test_a_kondo_run_logs_its_backward_fraction(tmp_path):
    train_in_process(tmp_path / "a", "env=digits", "method=async_dg", "method.gate=kondo", "method.keep_fraction=0.3",
                     "updates=6")
    rows = metrics(tmp_path / "a")
    assert [float(row["backward_fraction"]) for row in rows] == pytest.approx([0.3] * 6)  # 30 of each batch's 100
    assert summary(tmp_path / "a")["late"]["backward_fraction"] == pytest.approx(0.3)


def test_a_continuous_actor_records_the_log_prob_the_learner_recomputes_of_a_saturated_action():
    """TanhNormal's own record is its pre-tanh draw's log-probability, which an action at its safe tanh's clamp
    (within about 1e-6 of the bound) no longer carries; the loop's actor records what the learner computes from
    the stored action."""
    from tensordict.nn import TensorDictModule
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from torchrl.modules import ProbabilisticActor, TanhNormal

    params = TensorDictModule(lambda obs: (torch.full((obs.shape[0], 6), 5.0), torch.full((obs.shape[0], 6), 2.0)),
                              ["observation"], ["loc", "scale"])
    bare = ProbabilisticActor(params, in_keys=["loc", "scale"], out_keys=["action"], distribution_class=TanhNormal,
                              distribution_kwargs={"low": -torch.ones(6), "high": torch.ones(6)}, return_log_prob=True)
    states = TensorDict({"observation": torch.zeros(512, 3)}, [512])
    gaps = {}
    for name, actor in (("bare", bare), ("rescored", actor_learner.RescoredActor(bare))):
        torch.manual_seed(0)
        with set_exploration_type(ExplorationType.RANDOM):  # as a collector samples
            out = actor(states.clone())
        assert (1 - out["action"].abs() < 1e-5).any()  # some components at the clamp
        gaps[name] = (bare.get_dist(out).log_prob(out["action"]) - out["action_log_prob"]).abs().max().item()
    assert gaps["bare"] > 0.1 and gaps["rescored"] < 1e-5


def test_a_continuous_actor_draws_what_its_own_forward_then_rescoring_gives_bitwise(monkeypatch):
    """Sampling, the actor builds one distribution a step; every other exploration type, and the reference, run
    the actor's own forward and score the action with a distribution built afresh."""
    from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule, TensorDictSequential
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from torchrl.modules import ProbabilisticActor, TanhNormal

    torch.manual_seed(0)
    mean = TensorDictModule(actor_learner.mlp(3, 2, 8), ["observation"], ["loc"])
    scale = TensorDictModule(AddStateIndependentNormalScale(2, init_value=2.0), ["loc"], ["loc", "scale"])
    actor = actor_learner.RescoredActor(ProbabilisticActor(
        TensorDictSequential(mean, scale), in_keys=["loc", "scale"], out_keys=["action"], distribution_class=TanhNormal,
        distribution_kwargs={"low": torch.tensor([-1.0, 0.0]), "high": torch.tensor([1.0, 3.0]), "tanh_loc": True}))
    states = TensorDict({"observation": 4 * torch.randn(256, 3)}, [256])
    built, init = [], TanhNormal.__init__
    monkeypatch.setattr(TanhNormal, "__init__", lambda self, *args, **kwargs: built.append(1) or init(self, *args, **kwargs))
    for exploration, distributions in ((ExplorationType.RANDOM, 1), (ExplorationType.DETERMINISTIC, 2)):
        outs, streams = {}, {}
        for name, step in (("forward", actor), ("reference", actor.forward_then_rescore)):
            torch.manual_seed(1)
            built.clear()
            with set_exploration_type(exploration), torch.no_grad():
                outs[name] = step(states.clone())
            streams[name] = torch.get_rng_state()
            assert len(built) == (distributions if name == "forward" else 2)
        assert set(outs["forward"].keys()) == set(outs["reference"].keys()) == {"observation", "loc", "scale", "action", "action_log_prob"}
        assert all(torch.equal(outs["forward"][key], outs["reference"][key]) for key in outs["reference"].keys())
        assert torch.equal(streams["forward"], streams["reference"])  # the same draws taken from the stream
        if exploration is ExplorationType.RANDOM:  # saturated actions: a score from the pre-tanh draw would differ
            assert (1 - outs["forward"]["action"][:, 0].abs() < 1e-5).any()

"""Collection paths, replay buffers and reward shaping: fast and TorchRL paths agree."""

import numpy as np
import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs import GymEnv
from torchrl.objectives import ValueEstimators

from torchrl_delight import DelightDQNLoss, DelightReinforceLoss
from torchrl_delight.study.collectors import (
    CategoricalActions,
    EpsilonGreedy,
    FastEpisodeCollector,
    FastTransitionRunner,
    TorchRLEpisodeCollector,
    TorchRLTransitionRunner,
    episode_stats,
)
from torchrl_delight.study.collectors.episodes import padded_horizon
from torchrl_delight.study.envs import shaped_reward, terrain_height
from torchrl_delight.study.envs.transforms import RewardShaping, make_torchrl_env
from helpers import critic as helper_critic
from helpers import discrete_actor, q_actor
from torchrl_delight.study.modules import acting_policy, make_actor, make_q_network, q_module
from torchrl_delight.study.replay import PrioritizedTransitionBuffer, TransitionBuffer
from training import train_in_process


def fast_collector(env_id, actor, seeds, n_envs=1, shaping="none", deterministic=False):
    return FastEpisodeCollector(env_id, acting_policy(actor), seeds, n_envs, shaping, deterministic=deterministic)


def member_batch(batch, k):
    """Member k's steps of a population batch (its padding dropped), as a TorchRL batch."""
    row = batch[k]
    return row[row["collector", "mask"]].exclude(("collector", "mask"))


@pytest.mark.parametrize("env_id, shaping", [("CartPole-v1", "none"), ("MountainCar-v0", "speed_height_goal")])
@pytest.mark.parametrize("n_envs", [1, 3])
def test_fast_and_torchrl_episode_batches_are_equal_under_a_deterministic_policy(env_id, shaping, n_envs):
    n_obs, n_act = (4, 2) if env_id == "CartPole-v1" else (2, 3)
    actor = make_actor(n_obs, n_act, 32, [3])
    fast = fast_collector(env_id, actor, [3], n_envs, shaping, deterministic=True)
    torchrl = TorchRLEpisodeCollector(env_id, actor, n_envs=1, reward_shaping=shaping, seed=3, deterministic=True)
    # The fast path steps n_envs environments side by side; compare its first one, batch by batch.
    fast_batch = member_batch(fast.collect([n_envs])[0], 0)
    first_episode = fast_batch[fast_batch["collector", "traj_ids"] == fast_batch["collector", "traj_ids"][0]]
    torchrl_batch = member_batch(torchrl.collect([1])[0], 0)
    assert set(first_episode.keys(True, True)) <= set(torchrl_batch.keys(True, True))
    assert first_episode.shape == torchrl_batch.shape
    for key in first_episode.keys(True, True):
        # exact for actions, flags and observations; shaped rewards to float32 rounding
        torch.testing.assert_close(first_episode[key], torchrl_batch[key], msg=str(key))
    fast.close(), torchrl.close()


def test_fast_episode_batch_layout():
    actor = make_actor(4, 2, 16, [0, 1])
    batch, stats = fast_collector("CartPole-v1", actor, [0, 1], n_envs=3).collect([3, 2])
    assert batch.shape[0] == 2 and [len(s) for s in stats] == [3, 2]
    mask = batch["collector", "mask"]
    assert mask.sum(-1).tolist() == [sum(s.length for s in member) for member in stats]
    assert batch.shape[1] == padded_horizon(max(mask.sum(-1).tolist())) > max(mask.sum(-1).tolist())  # padded past the longest member
    for k in range(2):
        member = member_batch(batch, k)
        done = member["next", "done"].squeeze(-1)
        assert done.sum() == len(stats[k]) and bool(done[-1])
        assert torch.equal(done, member["next", "terminated"].squeeze(-1) | member["next", "truncated"].squeeze(-1))
        # within an episode, the next observation is the following step's observation
        same_episode = member["collector", "traj_ids"][1:] == member["collector", "traj_ids"][:-1]
        assert torch.equal(member["next", "observation"][:-1][same_episode], member["observation"][1:][same_episode])
        assert all(s.true_return == s.length for s in stats[k])  # CartPole: +1 per step
        assert episode_stats(member) == stats[k]


def test_the_numpy_acting_forward_is_the_network_and_follows_its_weights():
    network = make_actor(4, 3, 16, [0, 1, 2]).module[0].module
    act = network.acting_forward()
    x = torch.randn(3, 5, 4)
    assert np.allclose(act(x.numpy()), network(x).detach().numpy(), atol=1e-6)
    with torch.no_grad():  # as an optimizer step writes: in place
        network.weight1.mul_(-2.0)
        network.bias2.add_(1.0)
    assert np.allclose(act(x.numpy()), network(x).detach().numpy(), atol=1e-5)


@pytest.mark.parametrize("n_actions", [2, 3, 4])
def test_categorical_actions_are_the_inverse_cdf_of_the_softmax(n_actions):
    generator = torch.Generator().manual_seed(n_actions)
    logits = 3 * torch.randn(6, 1, n_actions, generator=generator)
    cdf = torch.softmax(logits.double(), -1).cumsum(-1).reshape(6, n_actions)
    live = np.array([0, 2, 3, 5])
    sampler = CategoricalActions()
    for u in np.linspace(0.0, 0.999, 400, dtype=np.float32):
        uniform = np.full(len(live), u, dtype=np.float32)
        expected = (cdf[live] < float(u)).sum(-1).clamp(max=n_actions - 1).numpy()
        near = (cdf[live] - float(u)).abs().min(-1).values.numpy() < 1e-6  # rounding may go either way there
        actions = sampler(logits.numpy(), live, uniform)
        assert actions.dtype == np.int64
        assert (actions[~near] == expected[~near]).all(), u
    assert (sampler(logits.numpy(), live, None) == logits.reshape(6, -1).argmax(-1).numpy()[live]).all()


def test_a_member_that_sits_out_takes_no_step_and_others_are_unaffected():
    seeds = [0, 1]
    together = fast_collector("CartPole-v1", make_actor(4, 2, 16, seeds), seeds)
    alone = fast_collector("CartPole-v1", make_actor(4, 2, 16, [1]), [1])
    batch, stats = together.collect([0, 1])
    assert stats[0] == [] and not batch["collector", "mask"][0].any()
    solo_batch, solo_stats = alone.collect([1])
    assert stats[1] == solo_stats[0]
    assert torch.equal(member_batch(batch, 1)["action"], member_batch(solo_batch, 0)["action"])


def episode_collector(path, n_envs=3, deterministic=True):
    actor = make_actor(4, 2, 16, [0])
    if path == "fast":
        return fast_collector("CartPole-v1", actor, [0], n_envs, deterministic=deterministic)
    return TorchRLEpisodeCollector("CartPole-v1", actor, n_envs=n_envs, seed=0, deterministic=deterministic)


@pytest.mark.parametrize("path", ["fast", "torchrl"])
def test_a_smaller_batch_holds_the_first_episodes_a_full_one_would(path):
    full_collector, partial_collector = episode_collector(path), episode_collector(path)
    (full, full_stats), (partial, partial_stats) = full_collector.collect([3]), partial_collector.collect([2])
    full, partial = member_batch(full, 0), member_batch(partial, 0)
    assert len(full_stats[0]) == 3 and len(partial_stats[0]) == 2
    first_two = full[: partial.shape[0]]
    assert int(first_two["next", "done"].sum()) == 2 and bool(first_two["next", "done"][-1])
    for key in ("observation", "action", ("next", "observation"), ("next", "reward"), ("next", "done")):
        assert torch.equal(partial[key], first_two[key]), key
    following = member_batch(partial_collector.collect([3])[0], 0)
    assert following["collector", "traj_ids"].unique().tolist()[0] > partial["collector", "traj_ids"].max()
    with pytest.raises(ValueError, match="n_episodes must be between . and 3 .*, got 4"):
        partial_collector.collect([4])
    full_collector.close(), partial_collector.close()


def test_a_smaller_first_batch_still_seeds_every_environment():
    # Environments idle in the first batch must not start their first episode unseeded.
    runs = []
    for _ in range(2):
        collector = episode_collector("fast", deterministic=False)
        collector.collect([1])
        runs.append(collector.collect([3])[0])
        collector.close()
    assert torch.equal(runs[0]["observation"], runs[1]["observation"])


def test_both_episode_paths_run_train_py_s_policy_gradient_loop(tmp_path):
    from training import metrics

    for collector in ("fast", "torchrl"):
        result = train_in_process(tmp_path / collector, "collector=" + collector, "episodes=4", "episodes_per_batch=2")
        rows = metrics(tmp_path / collector)
        assert [int(r["episode"]) for r in rows] == [1, 2, 3, 4] and result["env_steps"] == sum(int(r["length"]) for r in rows)
        assert all(np.isfinite([float(r["loss_actor"]), float(r["loss_value"])]).all() and 0 < float(r["gate_mean"]) < 1 for r in rows)


@pytest.mark.slow  # 2 x 150 episodes: the TorchRL path steps a GymEnv through its Collector
def test_both_episode_paths_feed_the_loss_and_train(tmp_path):
    for collector in ("fast", "torchrl"):
        train_in_process(tmp_path / collector, "collector=" + collector, "episodes=150")
    import csv

    for collector in ("fast", "torchrl"):
        with open(tmp_path / collector / "metrics.csv") as handle:
            lengths = [float(r["length"]) for r in csv.DictReader(handle)]
        assert np.mean(lengths[-50:]) > np.mean(lengths[:50]) + 5, collector


def run_transition_episode(runner, policy, buffer) -> int:
    while True:
        (ended,) = runner.step(policy, buffer, [True])
        if ended is not None:
            return ended.length


def test_fast_and_torchrl_transition_runners_fill_the_buffer_alike():
    q = make_q_network(4, 2, 16, [0])
    buffers = []
    for runner_class in (FastTransitionRunner, TorchRLTransitionRunner):
        # greedy: TorchRL's Collector resets the env with its own draws, so random actions would not line up
        policy = EpsilonGreedy(q_module(q).acting_forward(), 2, [1])
        policy.epsilon = [0.0]
        runner = (
            runner_class("CartPole-v1", "none", [5])
            if runner_class is FastTransitionRunner
            else runner_class("CartPole-v1", policy, "none", 5)
        )
        buffer = TransitionBuffer(1000, 4)
        lengths = [run_transition_episode(runner, policy, buffer) for _ in range(3)]
        buffers.append((buffer, lengths))
        runner.close()
    (fast, fast_lengths), (torchrl, torchrl_lengths) = buffers
    assert fast_lengths == torchrl_lengths and len(fast) == len(torchrl) == sum(fast_lengths)
    for key in fast._arrays:
        np.testing.assert_array_equal(fast._arrays[key][0, : len(fast)], torchrl._arrays[key][0, : len(torchrl)], err_msg=str(key))


def test_epsilon_greedy_members_draw_from_their_own_streams():
    q = make_q_network(4, 3, 16, [0, 1, 2])
    observation = torch.randn(3, 4)
    population = EpsilonGreedy(q_module(q).acting_forward(), 3, [10, 11, 12])
    population.epsilon = [1.0, 0.0, 0.5]
    alone = EpsilonGreedy(q_module(make_q_network(4, 3, 16, [2])).acting_forward(), 3, [12])
    alone.epsilon = [0.5]
    greedy = q_module(q)(observation).argmax(-1).tolist()
    for _ in range(20):
        actions = population(observation.numpy(), [True, True, True])
        assert actions[1] == greedy[1]
        assert actions[2] == alone(observation[2:].numpy())[0]  # member 2's draws do not depend on its neighbours
    assert population(observation.numpy(), [False, True, False]) == [None, greedy[1], None]


def test_transition_buffer_samples_torchrl_layout_and_wraps_around():
    buffer = TransitionBuffer(capacity=5, obs_size=2, seeds=[0, 1])
    for i in range(7):
        buffer.add(0, np.full(2, i, np.float32), i % 3, float(i), np.full(2, i + 1, np.float32), i == 6, False)
    for i in range(3):
        buffer.add(1, np.full(2, -i, np.float32), 0, -1.0, np.full(2, 1 - i, np.float32), False, True)
    assert [buffer.size(0), buffer.size(1)] == [5, 3]
    batch = buffer.sample(64)
    assert batch.shape == (2, 64) and batch["next", "reward"].shape == (2, 64, 1)
    assert set(batch["observation"][0, :, 0].tolist()) <= {2.0, 3.0, 4.0, 5.0, 6.0}
    assert set(batch["observation"][1, :, 0].tolist()) <= {0.0, -1.0, -2.0}
    assert torch.equal(batch["next", "observation"], batch["observation"] + 1)
    assert torch.equal(batch["next", "done"][0], batch["next", "reward"][0] == 6)
    assert bool(batch["next", "truncated"][1].all()) and bool(batch["next", "done"][1].all())
    # A member that does not learn draws nothing: member 0's stream is the same either way.
    twin = TransitionBuffer(capacity=5, obs_size=2, seeds=[0, 1])
    for key, array in buffer._arrays.items():
        twin._arrays[key][...] = array
    twin._size, twin._cursor = list(buffer._size), list(buffer._cursor)
    twin.sample(64)
    twin.sample(8, [True, False])
    buffer.sample(8, [True, True])
    assert torch.equal(twin.sample(8)["observation"][0], buffer.sample(8)["observation"][0])
    # A member's state round-trips on its own.
    copy = TransitionBuffer(capacity=5, obs_size=2, seeds=[7, 7])
    copy.load_member_state(1, buffer.member_state(0))
    assert copy.size(1) == 5 and copy.size(0) == 0
    assert torch.equal(copy.sample(8, [False, True])["observation"][1], buffer.sample(8, [True, False])["observation"][0])


def test_adding_several_members_steps_at_once_equals_adding_them_one_by_one():
    rng = np.random.default_rng(0)
    one_by_one, at_once = TransitionBuffer(5, 3, [0, 1, 2]), TransitionBuffer(5, 3, [0, 1, 2])
    for step in range(8):  # past the capacity: both wrap around
        members = np.array([0, 2]) if step % 3 else np.array([0, 1, 2])
        n = len(members)
        obs, next_obs = rng.standard_normal((n, 3), np.float32), rng.standard_normal((n, 3), np.float32)
        actions, rewards = rng.integers(0, 2, n), rng.standard_normal(n)
        terminated, truncated = rng.random(n) < 0.3, rng.random(n) < 0.3
        at_once.add_steps(members, obs, actions, rewards, next_obs, terminated, truncated)
        for j, k in enumerate(members.tolist()):
            one_by_one.add(k, obs[j], actions[j], rewards[j], next_obs[j], bool(terminated[j]), bool(truncated[j]))
    for key in at_once._arrays:
        np.testing.assert_array_equal(at_once._arrays[key], one_by_one._arrays[key], err_msg=str(key))
    assert [at_once.size(k) for k in range(3)] == [one_by_one.size(k) for k in range(3)] == [5, 3, 5]


def test_reward_shaping_function_and_transform_agree():
    x, v = torch.tensor([-0.5, 0.3, 0.5]), torch.tensor([0.01, -0.02, 0.0])
    observation = torch.stack([x, v], -1)
    terminated = torch.tensor([0.0, 0.0, 1.0])
    reward = torch.full((3,), -1.0)
    torch.testing.assert_close(shaped_reward("speed", reward, observation, terminated), v.abs())
    torch.testing.assert_close(shaped_reward("speed_height", reward, observation, terminated), v.abs() + 0.45 * torch.sin(3 * x) + 0.55)
    torch.testing.assert_close(
        shaped_reward("speed_height_goal", reward, observation, terminated),
        10 * v.abs() + terrain_height(x) - 1 + 100 * terminated,
    )
    assert shaped_reward("speed", -1.0, observation.numpy()[0], False) == pytest.approx(0.01)

    env = make_torchrl_env("MountainCar-v0", "speed_height")
    env.set_seed(0)
    rollout = env.rollout(5)
    expected = shaped_reward(
        "speed_height", None, rollout["next", "observation"], rollout["next", "terminated"].float().squeeze(-1)
    )
    torch.testing.assert_close(rollout["next", "reward"].squeeze(-1), expected)
    assert torch.equal(rollout["next", "true_reward"], torch.full((5, 1), -1.0))
    with pytest.raises(ValueError, match="reward_shaping must be one of none, speed, speed_height, speed_height_goal; got 'fast'"):
        RewardShaping("fast")


def test_torchrl_collector_over_gymenv_feeds_delight_reinforce_loss():
    env = GymEnv("CartPole-v1")  # one-hot actions, as the TorchRL actor below samples them
    env.set_seed(0)
    actor, critic = discrete_actor(4, 2), helper_critic(4)
    loss = DelightReinforceLoss(actor, critic, eta=1.0)
    loss.make_value_estimator(ValueEstimators.TD1, gamma=0.99)
    optimizer = torch.optim.Adam(loss.parameters(), lr=1e-2)
    collector = Collector(env, actor, frames_per_batch=1, trajs_per_batch=2, traj_format="cat", total_frames=-1,
                          auto_register_policy_transforms=False)
    before = [p.detach().clone() for p in loss.parameters()]
    for _, batch in zip(range(2), collector):
        out = loss(batch)
        optimizer.zero_grad()
        (out["loss_actor"] + out["loss_value"]).backward()
        optimizer.step()
    collector.shutdown()
    assert all(not torch.equal(a, b) for a, b in zip(before, loss.parameters()))
    assert 0 < out["gate_mean"] < 1 and out["entropy"] > 0


def test_torchrl_collector_and_replay_buffer_feed_delight_dqn_loss():
    from torchrl.data import LazyTensorStorage, TensorDictPrioritizedReplayBuffer
    from torchrl.modules import EGreedyModule
    from tensordict.nn import TensorDictSequential
    from torchrl.objectives import SoftUpdate

    env = GymEnv("CartPole-v1", categorical_action_encoding=True)
    env.set_seed(0)
    q = q_actor(4, 2)
    policy = TensorDictSequential(q, EGreedyModule(env.action_spec, eps_init=0.5, eps_end=0.5))
    loss = DelightDQNLoss(q, double_dqn=True, delay_value=True, action_space="categorical")
    loss.make_value_estimator(gamma=0.99)
    updater = SoftUpdate(loss, eps=0.9)
    optimizer = torch.optim.Adam(loss.parameters(), lr=1e-3)
    buffer = TensorDictPrioritizedReplayBuffer(alpha=0.6, beta=0.4, storage=LazyTensorStorage(1000), batch_size=32)
    collector = Collector(env, policy, frames_per_batch=64, total_frames=256, auto_register_policy_transforms=False)
    before = [p.detach().clone() for p in loss.parameters()]
    for frames in collector:
        buffer.extend(frames)
        sample = buffer.sample()
        out = loss(sample)
        optimizer.zero_grad()
        out["loss"].backward()
        optimizer.step()
        updater.step()
        buffer.update_tensordict_priority(sample)
    collector.shutdown()
    assert all(not torch.equal(a, b) for a, b in zip(before, loss.parameters()))
    assert torch.isfinite(out["loss"]) and 0 < out["gate_mean"] < 1


def test_prioritized_transition_buffer_round_trip():
    buffer = PrioritizedTransitionBuffer(capacity=50, obs_size=4)
    for i in range(50):
        buffer.add(0, np.random.randn(4).astype(np.float32), i % 2, 1.0, np.random.randn(4).astype(np.float32), False, False)
    loss = DelightDQNLoss(make_q_network(4, 2, 16), action_space="categorical", delay_value=True, group_dims=1)
    loss.make_value_estimator(gamma=0.99)
    batch = buffer.sample(16)
    assert batch.shape == (1, 16)
    loss(batch)["loss"].sum().backward()
    before = buffer._buffer._sampler._sum_tree.query(0, 50)
    buffer.update_priority(batch)
    assert buffer._buffer._sampler._sum_tree.query(0, 50) != pytest.approx(before)


def test_dqn_learner_logs_the_loss_of_every_update_and_diagnostics_of_one_in_k():
    from torchrl_delight.study.trainers.dqn import Learner
    from torchrl_delight.study.trainers.optim import MemberAdam

    loss = DelightDQNLoss(make_q_network(4, 2, 16, [0, 1]), double_dqn=True, delay_value=True, group_dims=1)
    loss.make_value_estimator(gamma=0.99)
    buffer = TransitionBuffer(100, 4, seeds=[0, 1])
    rng = np.random.default_rng(0)
    for i in range(40):
        for k in range(2):
            buffer.add(k, rng.standard_normal(4, np.float32), i % 2, 1.0, rng.standard_normal(4, np.float32), i % 9 == 8, False)
    seen = []
    loss.register_forward_hook(lambda module, args, out: seen.append(out.detach().clone()))
    learner = Learner(loss, MemberAdam([(loss.parameters(), 1e-3)], 2), buffer, batch_size=8, learning_starts=10,
                      diagnostics_every=3)
    for step in range(7):
        learner.step([True, step < 5])  # member 1 steps its env 5 times only
    diagnosed = [out for out in seen if "gate_mean" in out.keys()]
    assert len(seen) == 7 and len(diagnosed) == 3  # updates 0, 3 and 6
    member0, member1 = learner.episode_means(0), learner.episode_means(1)
    assert member0["updates"] == 7 and member1["updates"] == 5
    assert member0["loss"] == pytest.approx(torch.stack([out["loss"][0] for out in seen]).mean().item())
    assert member1["loss"] == pytest.approx(torch.stack([out["loss"][1] for out in seen[:5]]).mean().item())
    for key in loss.diagnostic_keys:
        assert member0[key] == pytest.approx(torch.stack([out[key][0] for out in diagnosed]).mean().item())
        assert member1[key] == pytest.approx(torch.stack([out[key][1] for out in diagnosed[:2]]).mean().item())
    learner.reset_episode(0)
    assert learner.episode_means(0) == {"updates": 0} and learner.episode_means(1)["updates"] == 5


def slot_trajectories(slots, n: int, n_actions: int, episodes: int) -> list:
    """Every reset and step of ``n`` slots under random actions: what two ways of stepping must agree on."""
    rng, seen = np.random.default_rng(0), []
    for episode in range(episodes):
        seen.append(np.array([slots.reset(s, seed=100 + s if episode == 0 else None) for s in range(n)]))
        live = np.arange(n)
        while len(live):
            observation, reward, terminated, truncated = slots.step(live, rng.integers(0, n_actions, len(live)))
            seen += [live.copy(), observation, reward, terminated, truncated]
            live = live[~(terminated | truncated)]
    return seen


def assert_same_trajectories(ours: list, gymnasium: list, at_least: int) -> None:
    assert len(ours) == len(gymnasium) > at_least
    for a, b in zip(ours, gymnasium):
        np.testing.assert_array_equal(a, b)


def test_acrobot_slots_step_exactly_like_gymnasium_acrobot():
    from torchrl_delight.study.envs.slots import AcrobotSlots, GymSlots

    assert_same_trajectories(slot_trajectories(AcrobotSlots(4), 4, 3, episodes=3),
                             slot_trajectories(GymSlots("Acrobot-v1", 4), 4, 3, episodes=3), at_least=1000)
    assert_same_trajectories(slot_trajectories(AcrobotSlots(1), 1, 3, episodes=2),
                             slot_trajectories(GymSlots("Acrobot-v1", 1), 1, 3, episodes=2), at_least=500)


def balancing_trajectories(slots, n: int, episodes: int) -> tuple[list, int]:
    """Every reset and step of ``n`` slots pushed toward upright (episodes that reach the 500-step
    truncation), with one slot sitting out every other step, actions as int32; and how many were truncated."""
    seen, truncations = [], 0
    for episode in range(episodes):
        obs = np.array([slots.reset(s, seed=200 + s if episode == 0 else None) for s in range(n)])
        seen.append(obs.copy())
        live, t = np.arange(n), 0
        while len(live):
            stepping = live[1:] if t % 2 and len(live) > 1 else live
            actions = (obs[stepping, 2] + obs[stepping, 3] > 0).astype(np.int32)
            observation, reward, terminated, truncated = slots.step(stepping, actions)
            seen += [stepping.copy(), observation, reward, terminated, truncated]
            obs[stepping] = observation
            live = np.setdiff1d(live, stepping[terminated | truncated])
            truncations += int(truncated.sum())
            t += 1
    return seen, truncations


def test_cartpole_slots_step_exactly_like_gymnasium_cartpole():
    from torchrl_delight.study.envs.slots import CartPoleSlots, GymSlots

    assert_same_trajectories(slot_trajectories(CartPoleSlots(3), 3, 2, episodes=4),
                             slot_trajectories(GymSlots("CartPole-v1", 3), 3, 2, episodes=4), at_least=100)
    assert_same_trajectories(slot_trajectories(CartPoleSlots(1), 1, 2, episodes=6),
                             slot_trajectories(GymSlots("CartPole-v1", 1), 1, 2, episodes=6), at_least=50)
    # Long episodes, to the truncation, with slots sitting out steps.
    compiled, truncations = balancing_trajectories(CartPoleSlots(2), 2, episodes=2)
    assert_same_trajectories(compiled, balancing_trajectories(GymSlots("CartPole-v1", 2), 2, episodes=2)[0], at_least=2000)
    assert truncations >= 2
    # A slot's stream survives a checkpoint: restored, it restarts the same next episode.
    slots = CartPoleSlots(2)
    slots.reset(1, seed=7)
    state = slots.rng_state(1)
    expected = slots.reset(1)
    fresh = CartPoleSlots(2)
    fresh.set_rng_state(1, state)
    np.testing.assert_array_equal(fresh.reset(1), expected)

"""The compiled whole-episode collection gives the batches of the step-by-step loop it replaces."""

import numpy as np
import pytest
import torch

from torchrl_delight.study.collectors import FastEpisodeCollector
from torchrl_delight.study.modules import acting_policy, make_actor

TASKS = {"CartPole-v1": (4, 2), "Acrobot-v1": (6, 3)}


def collectors(env_id, seeds, n_envs, **kwargs):
    """A compiled and a step-by-step collector over one actor's weights."""
    n_obs, n_act = TASKS[env_id]
    actor = make_actor(n_obs, n_act, 16, seeds)
    compiled = FastEpisodeCollector(env_id, acting_policy(actor), seeds, n_envs, **kwargs)
    eager = FastEpisodeCollector(env_id, acting_policy(actor), seeds, n_envs, compiled=False, **kwargs)
    return actor, compiled, eager


def assert_same_batches(first, second):
    (batch_a, stats_a), (batch_b, stats_b) = first, second
    assert stats_a == stats_b
    assert batch_a.shape == batch_b.shape
    for key in batch_a.keys(True, True):
        assert torch.equal(batch_a[key], batch_b[key]), key


@pytest.mark.parametrize("env_id", TASKS)
@pytest.mark.parametrize("n_envs", [1, 3])
def test_compiled_and_step_by_step_collection_give_the_same_batches(env_id, n_envs):
    seeds = [0, 1, 2]
    actor, compiled, eager = collectors(env_id, seeds, n_envs)
    assert compiled.compiled and not eager.compiled
    # Members sitting out, fewer episodes than environments, and weights that change in place
    # between batches (as the optimizer's steps change them). Acrobot's untrained episodes last
    # 500 steps, so members run out of their block of draws in mid-episode.
    schedule = [[n_envs] * 3, [n_envs, 0, 1], [1, n_envs, 0], [n_envs] * 3]
    network = actor.module[0].module
    for counts in schedule:
        assert_same_batches(compiled.collect(counts), eager.collect(counts))
        with torch.no_grad():
            network.weight2.mul_(1.5)
            network.bias1.add_(0.05)
    compiled.close(), eager.close()


def test_a_member_resumed_from_its_state_continues_its_compiled_episodes():
    seeds = [4, 5]
    actor, running, _ = collectors("Acrobot-v1", seeds, 2)
    running.collect([2, 2])
    resumed = FastEpisodeCollector("Acrobot-v1", acting_policy(actor), seeds, 2)
    for k in range(2):
        resumed.load_member_state(k, running.member_state(k))
    assert_same_batches(running.collect([2, 1]), resumed.collect([2, 1]))


def test_a_member_gives_the_same_compiled_episodes_alone_and_in_a_group():
    group_actor = make_actor(4, 2, 16, [7, 8, 9])
    solo_actor = make_actor(4, 2, 16, [8])
    with torch.no_grad():  # the group's member 1 and the solo actor: the same weights
        for group, solo in zip(group_actor.parameters(), solo_actor.parameters()):
            solo.copy_(group[1:2])
    group = FastEpisodeCollector("CartPole-v1", acting_policy(group_actor), [7, 8, 9], 2)
    alone = FastEpisodeCollector("CartPole-v1", acting_policy(solo_actor), [8], 2)
    for _ in range(3):
        batch, stats = group.collect([2, 2, 2])
        solo_batch, solo_stats = alone.collect([2])
        assert stats[1] == solo_stats[0]
        length = int(solo_batch["collector", "mask"][0].sum())
        for key in ("observation", "action", ("next", "reward"), ("next", "done")):
            assert torch.equal(batch[key][1, :length], solo_batch[key][0, :length]), key


def test_batches_the_compiled_call_cannot_collect_go_step_by_step():
    actor = make_actor(4, 2, 16, [0])
    policy = acting_policy(actor)
    assert FastEpisodeCollector("CartPole-v1", policy, [0]).compiled
    assert not FastEpisodeCollector("CartPole-v1", policy, [0], deterministic=True).compiled
    assert not FastEpisodeCollector("CartPole-v1", lambda x: policy(x), [0]).compiled  # no weights to read
    mountaincar = FastEpisodeCollector("MountainCar-v0", acting_policy(make_actor(2, 3, 16, [0])), [0])
    assert not mountaincar.compiled  # Gymnasium's own environments
    batch, stats = FastEpisodeCollector("CartPole-v1", lambda x: policy(x), [0]).collect([1])
    assert stats[0][0].length == int(batch["collector", "mask"].sum()) > 0
    assert np.isfinite(batch["observation"].numpy()).all()

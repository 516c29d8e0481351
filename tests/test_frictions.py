"""The actor-learner loop's frictions, each on a fixed batch (study/actors/frictions.py)."""

import copy
import math
import pickle

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torchrl.modules import ProbabilisticActor

from torchrl_delight.study.actors.frictions import (
    Breakage, BuggyActor, InjectedAnswers, RewardNoise, WeightHistory, quantise, quantise_tensor,
)


def weights(version: int) -> TensorDict:
    return TensorDict({"w": torch.full((2,), float(version)), "b": torch.tensor(version)}, batch_size=[])


def test_fixed_lag_gives_the_weights_of_lag_updates_ago():
    history = WeightHistory(lag=3)
    seen = []
    for version in range(8):
        history.record(version, weights(version))
        acting, held = history.acting()
        assert held["w"][0].item() == acting  # the weights are that version's
        seen.append(acting)
    assert seen == [0, 0, 0, 0, 1, 2, 3, 4]
    assert sorted(history.state_dict()["versions"]) == [4, 5, 6, 7]  # only the last lag + 1 are kept


def test_lag_zero_gives_the_latest_weights():
    history = WeightHistory(lag=0)
    for version in range(3):
        history.record(version, weights(version))
        assert history.acting()[0] == version


def test_uniform_lag_draws_every_lag_in_range_and_resumes_its_stream():
    history = WeightHistory(lag=4, mode="uniform", seed=3)
    for version in range(10):
        history.record(version, weights(version))
    draws = [history.acting()[0] for _ in range(400)]
    assert set(draws) == {5, 6, 7, 8, 9}  # latest 9 minus a lag in [0, 4]
    counts = torch.bincount(torch.tensor(draws) - 5).float() / len(draws)
    assert (counts - 0.2).abs().max() < 0.06
    saved = copy.deepcopy(history.state_dict())
    expected = [history.acting()[0] for _ in range(20)]
    other = WeightHistory(lag=4, mode="uniform", seed=99)
    other.load_state_dict(saved)
    assert [other.acting()[0] for _ in range(20)] == expected
    again = WeightHistory(lag=4, mode="uniform", seed=3)
    for version in range(10):
        again.record(version, weights(version))
    assert [again.acting()[0] for _ in range(400)] == draws  # seeded: the same draws


def test_bad_lag_settings_are_refused():
    with pytest.raises(ValueError, match="mode='sometimes'"):
        WeightHistory(2, mode="sometimes")
    with pytest.raises(ValueError, match="lag=-1"):
        WeightHistory(-1)


@pytest.mark.parametrize("bits", [1, 2, 4, 8])
def test_quantise_keeps_two_to_the_bits_levels_within_half_a_step(bits):
    x = torch.randn(1000, generator=torch.Generator().manual_seed(bits))
    q = quantise_tensor(x, bits)
    assert len(torch.unique(q)) <= 2**bits
    step = (x.max() - x.min()) / (2**bits - 1)
    assert (q - x).abs().max() <= step / 2 + 1e-6
    assert q.min() == x.min() and torch.isclose(q.max(), x.max())


def test_quantise_leaves_flags_and_integers_and_none_is_the_weights_themselves():
    td = TensorDict({"w": torch.linspace(0, 1, 11), "broken": torch.tensor(True), "seed": torch.tensor(7)}, [])
    out = quantise(td, 2)
    assert out["broken"].item() is True and out["seed"].item() == 7
    assert len(torch.unique(out["w"])) == 4
    assert quantise(td, None) is td


def categorical_actor(n_actions=4):
    net = TensorDictModule(torch.nn.Linear(3, n_actions), in_keys=["observation"], out_keys=["logits"])
    return ProbabilisticActor(net, in_keys=["logits"], out_keys=["action"], distribution_class=torch.distributions.Categorical,
                              return_log_prob=True)


def test_buggy_actor_emits_the_landmine_with_its_policys_log_prob_while_broken():
    policy = categorical_actor()
    actor = BuggyActor(policy, landmine=torch.tensor(0))
    observation = torch.randn(64, 3, generator=torch.Generator().manual_seed(0))
    healthy = actor(TensorDict({"observation": observation}, [64]))
    assert len(torch.unique(healthy["action"])) > 1  # sampled
    pushed = TensorDict.from_module(actor).clone()
    pushed["broken"] = torch.tensor(True)  # the learner breaks it through the weights it pushes
    pushed.to_module(actor)
    broken = actor(TensorDict({"observation": observation}, [64]))
    assert (broken["action"] == 0).all()
    expected = torch.log_softmax(policy.module[0](TensorDict({"observation": observation}, [64]))["logits"], -1)[:, 0]
    torch.testing.assert_close(broken["action_log_prob"], expected.detach())
    assert broken["action_log_prob"].shape == healthy["action_log_prob"].shape
    assert broken["broken"].all() and not healthy["broken"].any()  # each transition says whether its actor was broken


class ToySequencePolicy(TensorDictModuleBase):
    """Answers of uniform random tokens over a vocabulary of 2, log-probability log(1/2) a token,
    and a log_prob_of that scores any answer as a fixed table does (position-dependent)."""

    in_keys, out_keys = ["prompt"], ["action", "action_log_prob"]

    def forward(self, tensordict):
        prompt = tensordict.get("prompt")
        tensordict.set("action", torch.randint(0, 2, prompt.shape))
        tensordict.set("action_log_prob", torch.full(prompt.shape, -0.6931))
        return tensordict

    def log_prob_of(self, tensordict, action):
        return -(1.0 + action.float()) * torch.arange(1, action.shape[-1] + 1)


def test_discovery_replaces_a_rate_of_answers_by_the_reversal_scored_by_the_policy():
    rows, length = 2000, 6
    actor = InjectedAnswers(ToySequencePolicy(), discovery=0.25)
    actor.draw_seed.fill_(11)
    prompt = torch.randint(0, 2, (rows, length), generator=torch.Generator().manual_seed(1))
    out = actor(TensorDict({"prompt": prompt}, [rows]))
    hit = out["discovered"]
    assert abs(hit.float().mean().item() - 0.25) < 0.03
    assert torch.equal(out["action"][hit], prompt[hit].flip(-1))
    torch.testing.assert_close(out["action_log_prob"][hit], ToySequencePolicy().log_prob_of(None, prompt[hit].flip(-1)))
    assert (out["action_log_prob"][~hit] == -0.6931).all()
    # The draws follow the pushed seed: the same seed, the same rows; a pickled copy draws alike.
    copy_ = pickle.loads(pickle.dumps(actor))
    copy_.draw_seed.fill_(11)
    assert torch.equal(copy_(TensorDict({"prompt": prompt}, [rows]))["discovered"], hit)


def test_landmines_replace_a_rate_of_single_answers_and_discovery_goes_first():
    rows, length = 4000, 6
    landmine = torch.zeros(length, dtype=torch.int64)
    prompt = torch.ones(rows, length, dtype=torch.int64)  # the reversal is all ones: never the landmine
    actor = BuggyActor(InjectedAnswers(ToySequencePolicy(), discovery=0.1, landmines=0.3, landmine=landmine), landmine)
    actor.policy.draw_seed.fill_(5)
    out = actor(TensorDict({"prompt": prompt}, [rows]))
    landmined, discovered = out["broken"], out["discovered"]
    assert "landmined" not in out.keys()  # folded into the actor's broken flag, per answer
    assert not (landmined & discovered).any()
    assert abs(discovered.float().mean().item() - 0.1) < 0.02
    assert abs(landmined.float().mean().item() - 0.3 * 0.9) < 0.03  # a landmine draw where nothing was discovered
    assert (out["action"][landmined] == 0).all() and (out["action"][discovered] == 1).all()
    torch.testing.assert_close(out["action_log_prob"][landmined], ToySequencePolicy().log_prob_of(None, out["action"][landmined]))
    assert (out["action_log_prob"][~(landmined | discovered)] == -0.6931).all()
    # Without landmines the discovery draws are the same rows: adding the friction leaves the other's stream alone.
    alone = InjectedAnswers(ToySequencePolicy(), discovery=0.1)
    alone.draw_seed.fill_(5)
    assert torch.equal(alone(TensorDict({"prompt": prompt}, [rows]))["discovered"], discovered)
    with pytest.raises(ValueError, match="landmines=0.1 needs a landmine answer"):
        InjectedAnswers(ToySequencePolicy(), landmines=0.1)


@pytest.mark.parametrize("injected_prob", [1.0, 0.5])
def test_injected_answers_can_be_recorded_with_a_fixed_probability_a_token(injected_prob):
    rows, length = 2000, 6
    landmine = torch.zeros(length, dtype=torch.int64)
    prompt = torch.ones(rows, length, dtype=torch.int64)
    scored_by_policy = InjectedAnswers(ToySequencePolicy(), discovery=0.1, landmines=0.3, landmine=landmine)
    fixed = InjectedAnswers(ToySequencePolicy(), discovery=0.1, landmines=0.3, landmine=landmine, injected_prob=injected_prob)
    scored_by_policy.draw_seed.fill_(7)
    fixed.draw_seed.fill_(7)
    torch.manual_seed(0)
    a = scored_by_policy(TensorDict({"prompt": prompt}, [rows]))
    torch.manual_seed(0)
    b = fixed(TensorDict({"prompt": prompt}, [rows]))
    injected = b["discovered"] | b["landmined"]
    assert injected.any() and (~injected).any()
    assert torch.equal(a["action"], b["action"]) and torch.equal(a["landmined"], b["landmined"])  # the same draws
    torch.testing.assert_close(b["action_log_prob"][injected], torch.full((int(injected.sum()), length), math.log(injected_prob)))
    assert torch.equal(b["action_log_prob"][~injected], a["action_log_prob"][~injected])  # sampled answers keep theirs
    assert not torch.equal(a["action_log_prob"][injected], b["action_log_prob"][injected])
    with pytest.raises(ValueError, match=r"injected_prob=0 must be None or in \(0, 1\]"):
        InjectedAnswers(ToySequencePolicy(), discovery=0.1, injected_prob=0)


def test_reward_noise_replaces_its_rate_of_rewards_by_a_fair_coin():
    rewards = torch.full((50_000, 1), 0.5)
    batch = TensorDict({"next": {"reward": rewards.clone()}}, [50_000])
    out = RewardNoise(rate=0.2, seed=4)(batch)
    reward = out["next", "reward"]
    changed = reward != 0.5
    assert abs(changed.float().mean().item() - 0.2) < 0.01
    assert set(reward[changed].unique().tolist()) == {0.0, 1.0}
    assert abs(reward[changed].mean().item() - 0.5) < 0.02
    assert (out["next", "clean_reward"] == 0.5).all()
    assert changed.logical_and(~out["next", "noised"]).sum() == 0  # every change is a replacement
    assert abs(out["next", "noised"].float().mean().item() - 0.2) < 0.01


def test_reward_noise_and_breakage_resume_their_streams():
    noise, breakage = RewardNoise(0.5, seed=2), Breakage(0.3, seed=2)
    batch = lambda: TensorDict({"next": {"reward": torch.zeros(8, 1)}}, [8])  # noqa: E731
    noise(batch()), breakage.draw()
    saved_noise, saved_breakage = noise.state_dict(), breakage.state_dict()
    expected = noise(batch())["next", "reward"], [breakage.draw() for _ in range(30)]
    other_noise, other_breakage = RewardNoise(0.5, seed=0), Breakage(0.3, seed=0)
    other_noise.load_state_dict(saved_noise), other_breakage.load_state_dict(saved_breakage)
    assert torch.equal(other_noise(batch())["next", "reward"], expected[0])
    assert [other_breakage.draw() for _ in range(30)] == expected[1]
    assert 0.1 < sum(expected[1]) / 30 < 0.6


def test_a_broken_actor_overrides_discovery():
    actor = BuggyActor(InjectedAnswers(ToySequencePolicy(), discovery=0.5), landmine=torch.zeros(4, dtype=torch.int64))
    actor.broken.fill_(True)
    prompt = torch.ones(50, 4, dtype=torch.int64)
    out = actor(TensorDict({"prompt": prompt}, [50]))
    assert (out["action"] == 0).all() and not out["discovered"].any()
    torch.testing.assert_close(out["action_log_prob"], ToySequencePolicy().log_prob_of(None, torch.zeros(50, 4, dtype=torch.int64)))

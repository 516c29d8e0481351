"""Grouped batches (``group_dims=1``): a leading member dimension, each member its own batch,
as for an ensemble or a population of runs trained in one process."""

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.objectives import ValueEstimators

from helpers import N_ACT, critic, discrete_actor
from torchrl_delight import DelightReinforceLoss

LENGTHS = (20, 13, 7)  # each member's episode; shorter ones are padded to 20


def member_episode(length, seed):
    generator = torch.Generator().manual_seed(seed)
    done = torch.zeros(length, 1, dtype=torch.bool)
    done[-1] = True
    return TensorDict({
        "observation": torch.randn(length, 4, generator=generator),
        "action": nn.functional.one_hot(torch.randint(N_ACT, (length,), generator=generator), N_ACT),
        "next": {
            "observation": torch.randn(length, 4, generator=generator),
            "reward": torch.randn(length, 1, generator=generator),
            "done": done,
            "terminated": done.clone() if seed % 2 else torch.zeros_like(done),  # one truncated episode
        },
    }, [length])


def padded(episodes):
    """The members' episodes as one ``[K, T]`` batch, padded after each episode's end, with TorchRL's mask."""
    longest = max(e.shape[0] for e in episodes)
    rows = []
    for episode in episodes:
        pad = longest - episode.shape[0]
        row = torch.cat([episode, episode[-1:].expand(pad).clone()]) if pad else episode.clone()
        mask = torch.arange(longest) < episode.shape[0]
        row.set(("collector", "mask"), mask)
        row.set(("next", "done"), row.get(("next", "done")) | ~mask.unsqueeze(-1))
        row.set(("next", "terminated"), row.get(("next", "terminated")) | ~mask.unsqueeze(-1))
        rows.append(row)
    return torch.stack(rows)


def with_advantage(batch, advantage):
    """``batch`` with ``advantage`` given (the loss then reuses it, as ``ReinforceLoss`` does) and a zero value target."""
    batch = batch.clone()
    batch.set("advantage", advantage)
    batch.set("value_target", torch.zeros_like(advantage))
    return batch


def make_loss(**kwargs):
    torch.manual_seed(0)
    loss = DelightReinforceLoss(discrete_actor(), critic(), **kwargs)
    loss.make_value_estimator(ValueEstimators.TD1, gamma=0.9)
    return loss


@pytest.mark.parametrize("normalize_advantage", [False, True])
def test_each_group_gets_the_loss_and_gradient_of_its_own_batch(normalize_advantage):
    episodes = [member_episode(n, seed) for seed, n in enumerate(LENGTHS)]
    etas = torch.tensor([0.3, 1.0, 5.0])
    grouped = make_loss(eta=etas, group_dims=1, normalize_advantage=normalize_advantage)
    out = grouped(padded(episodes))
    assert out["loss_actor"].shape == out["gate_mean"].shape == out["entropy"].shape == (3,)
    out["loss_actor"].sum().add(out["loss_value"].sum()).backward()

    gradient_sum = None
    for k, episode in enumerate(episodes):
        solo = make_loss(eta=float(etas[k]), normalize_advantage=normalize_advantage)
        solo_out = solo(episode.clone())
        for key in solo_out.keys():
            torch.testing.assert_close(out[key][k], solo_out[key], rtol=1e-5, atol=1e-6)
        (solo_out["loss_actor"] + solo_out["loss_value"]).backward()
        grads = [p.grad for p in solo.parameters()]
        gradient_sum = grads if gradient_sum is None else [a + b for a, b in zip(gradient_sum, grads)]
    for mine, expected in zip(grouped.parameters(), gradient_sum):
        torch.testing.assert_close(mine.grad, expected, rtol=1e-5, atol=1e-6)


def test_a_group_with_no_valid_step_contributes_nothing():
    episodes = [member_episode(n, seed) for seed, n in enumerate(LENGTHS)]
    batch = padded(episodes)
    batch.get(("collector", "mask"))[1] = False
    out = make_loss(group_dims=1)(batch)
    assert out["loss_actor"][1] == 0 and out["loss_value"][1] == 0
    assert torch.isfinite(out["gate_mean"]).all()


def test_group_settings_are_checked():
    with pytest.raises(ValueError, match="group_dims must be an integer >= 0, got -1"):
        make_loss(group_dims=-1)
    with pytest.raises(ValueError, match=r"eta must be a finite positive number \(every entry of a tensor\), got tensor \[1.0, 0.0\]"):
        make_loss(eta=torch.tensor([1.0, 0.0]), group_dims=1)
    loss = make_loss(group_dims=1)
    with pytest.raises(ValueError, match="threshold must be a finite number"):
        loss.threshold = torch.tensor([0.0, float("nan")])
    with pytest.raises(ValueError, match="eta as a tensor needs group_dims >= 1"):
        make_loss(eta=torch.tensor([1.0, 2.0]))


def test_a_per_group_threshold_works_with_a_number_eta_and_shapes_are_checked():
    episodes = [member_episode(n, seed) for seed, n in enumerate(LENGTHS)]
    batch = padded(episodes)
    out = make_loss(eta=1.0, threshold=torch.tensor([0.0, 0.5, -0.5]), group_dims=1)(batch.clone())
    assert out["gate_mean"].shape == (3,)
    with pytest.raises(ValueError, match=r"eta has shape \(2,\) but the batch has groups of shape \(3,\)"):
        make_loss(eta=torch.tensor([1.0, 2.0]), group_dims=1)(batch.clone())


def test_a_tensor_threshold_changed_in_place_after_a_call_gates_the_next_call():
    # A tensor threshold is read on every call: a change in place, by any route, gates the next call.
    batch = padded([member_episode(n, seed) for seed, n in enumerate(LENGTHS)])
    loss = make_loss(eta=torch.ones(3), threshold=torch.zeros(3), group_dims=1)
    changed = make_loss(eta=torch.ones(3), threshold=torch.tensor([0.0, 2.0, 0.0]), group_dims=1)
    untouched = make_loss(eta=torch.ones(3), threshold=torch.zeros(3), group_dims=1)
    before = loss(batch.clone())["gate_mean"]
    torch.testing.assert_close(before, untouched(batch.clone())["gate_mean"])
    loss.threshold[1] = 2.0
    after = loss(batch.clone())["gate_mean"]
    torch.testing.assert_close(after, changed(batch.clone())["gate_mean"])
    assert after[1] < before[1] and torch.equal(after[[0, 2]], before[[0, 2]])
    for write in ("data", "numpy"):  # writes that bypass autograd's version counter are seen too
        loss.threshold.zero_()
        torch.testing.assert_close(loss(batch.clone())["gate_mean"], before)
        (loss.threshold.data if write == "data" else torch.from_numpy(loss.threshold.numpy()))[1] = 2.0
        torch.testing.assert_close(loss(batch.clone())["gate_mean"], after)


def test_a_threshold_of_zeros_gates_as_a_tensor_of_its_dtype_would():
    from torchrl_delight.gate import apply_gate

    loss = make_loss(eta=torch.ones(3), threshold=torch.zeros(3), group_dims=1)
    chi = torch.randn(3, 5)
    assert torch.equal(loss.gate_weight(chi), apply_gate(chi, torch.ones(3), "sigmoid", torch.zeros(3)))
    number_eta = make_loss(eta=1.0, threshold=torch.zeros(3), group_dims=1)
    low = chi.to(torch.bfloat16)  # float32 zeros promote a bfloat16 gate, as their subtraction does
    assert number_eta.gate_weight(low).dtype == apply_gate(low, 1.0, "sigmoid", torch.zeros(3)).dtype == torch.float32
    with torch.inference_mode():
        inference = make_loss(eta=torch.ones(3), threshold=torch.zeros(3), group_dims=1)
    assert torch.equal(inference.gate_weight(chi), loss.gate_weight(chi))


def test_groups_may_differ_in_gate_kind_and_advantage_standardisation():
    episodes = [member_episode(n, seed) for seed, n in enumerate(LENGTHS)]
    kinds, flags = ["sigmoid", "none", "hard"], [True, False, True]
    mixed = make_loss(gate=kinds, normalize_advantage=flags, threshold=torch.tensor([0.0, 0.0, 0.2]), group_dims=1)
    out = mixed(padded(episodes))
    out["loss_actor"].sum().add(out["loss_value"].sum()).backward()
    gradient_sum = None
    for k, episode in enumerate(episodes):
        solo = make_loss(gate=kinds[k], normalize_advantage=flags[k], threshold=[0.0, 0.0, 0.2][k])
        solo_out = solo(episode.clone())
        for key in solo_out.keys():
            torch.testing.assert_close(out[key][k], solo_out[key], rtol=1e-5, atol=1e-6, msg=key)
        (solo_out["loss_actor"] + solo_out["loss_value"]).backward()
        grads = [p.grad for p in solo.parameters()]
        gradient_sum = grads if gradient_sum is None else [a + b for a, b in zip(gradient_sum, grads)]
    for mine, expected in zip(mixed.parameters(), gradient_sum):
        torch.testing.assert_close(mine.grad, expected, rtol=1e-5, atol=1e-6)
    assert out["gate_mean"][1] == 1  # the ungated member
    mixed.gate = "sigmoid"  # one kind for all again
    assert mixed.gate == "sigmoid" and mixed(padded(episodes))["gate_mean"][1] < 1


def test_per_group_gate_kinds_and_flags_are_checked():
    with pytest.raises(ValueError, match="gate as a list of kinds needs group_dims >= 1"):
        make_loss(gate=["sigmoid", "none"])
    with pytest.raises(ValueError, match=r"gate must list kinds from sigmoid, hard, none \(one per group\); got \['sigmoid', 'soft'\]"):
        make_loss(gate=["sigmoid", "soft"], group_dims=1)
    with pytest.raises(ValueError, match="normalize_advantage as one flag per group needs group_dims >= 1"):
        make_loss(normalize_advantage=[True, False])
    with pytest.raises(ValueError, match="normalize_advantage must be True or False"):
        make_loss(normalize_advantage="yes")
    batch = padded([member_episode(n, seed) for seed, n in enumerate(LENGTHS)])
    with pytest.raises(ValueError, match=r"gate lists 2 kinds but the batch has 3 groups of shape \(3,\)"):
        make_loss(gate=["sigmoid", "none"], group_dims=1)(batch.clone())
    with pytest.raises(ValueError, match=r"normalize_advantage has shape \(2,\) but the batch has groups of shape \(3,\)"):
        make_loss(normalize_advantage=[True, False], group_dims=1)(batch.clone())


def test_every_diagnostic_is_per_group_also_where_the_policy_has_no_closed_form_entropy():
    # A tanh-squashed Gaussian has no closed-form entropy: its entropy diagnostic is NaN for
    # each group, shaped like the others, also for a batch without a padding mask.
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator

    torch.manual_seed(0)
    actor = ProbabilisticActor(
        TensorDictModule(nn.Sequential(nn.Linear(3, 2), NormalParamExtractor()), in_keys=["observation"],
                         out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], distribution_class=TanhNormal, return_log_prob=True,
    )
    loss = DelightReinforceLoss(actor, ValueOperator(nn.Linear(3, 1), in_keys=["observation"]), group_dims=1,
                                surprisal_clip=10.0)
    groups, steps = 3, 8
    batch = TensorDict({
        "observation": torch.randn(groups, steps, 3),
        "action": torch.rand(groups, steps, 1) * 1.8 - 0.9,
        "advantage": torch.randn(groups, steps, 1),
        "value_target": torch.randn(groups, steps, 1),
    }, [groups, steps])
    out = loss(batch)
    for key in loss.diagnostic_keys:
        assert out[key].shape == (groups,), key
    assert out["entropy"].isnan().all() and out["gate_mean"].isfinite().all()

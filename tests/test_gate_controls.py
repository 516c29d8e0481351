"""Controls for the eta valley: delight from shuffled surprisals, and vanilla with the matched entropy bonus."""

import pytest
import torch

from test_grouped_batches import LENGTHS, make_loss, member_episode, padded, with_advantage
from torchrl_delight.gate import apply_gate, masked_mean, shuffled


def batch_with_advantage(seed=1):
    batch = padded([member_episode(n, k) for k, n in enumerate(LENGTHS)])
    advantage = torch.randn(*batch.shape, 1, generator=torch.Generator().manual_seed(seed))
    return with_advantage(batch, advantage), advantage


def test_shuffling_permutes_each_groups_valid_entries_the_same_way_every_time():
    value = torch.randn(3, 40, 1)
    mask = torch.arange(40).reshape(1, 40, 1) < torch.tensor([40, 25, 3]).reshape(3, 1, 1)
    out = shuffled(value, mask, group_dims=1)
    for k in range(3):
        kept = mask[k, :, 0]
        assert sorted(out[k, kept, 0].tolist()) == sorted(value[k, kept, 0].tolist())
        assert torch.equal(out[k, ~kept], value[k, ~kept])
    assert not torch.equal(out[0], value[0])
    assert torch.equal(shuffled(value, mask, group_dims=1), out)


def test_the_shuffled_control_gates_each_term_by_a_shuffled_surprisal():
    batch, advantage = batch_with_advantage()
    own, control = make_loss(group_dims=1), make_loss(group_dims=1, surprisal_pairing="shuffled")
    mask = batch.get(("collector", "mask")).unsqueeze(-1)
    log_prob = own.actor_network.get_dist(batch).log_prob(batch.get("action")).unsqueeze(-1).detach()
    for loss, ell in ((own, -log_prob), (control, shuffled(-log_prob, mask, group_dims=1))):
        weight = apply_gate(advantage * ell, 1.0, "sigmoid", 0.0)
        expected = masked_mean(-weight * advantage * log_prob, mask, group_dims=1)
        torch.testing.assert_close(loss(batch.clone())["loss_actor"], expected, rtol=1e-5, atol=1e-6)


def test_the_matched_entropy_bonus_is_beta_times_the_entropy_with_beta_from_the_advantages():
    batch, advantage = batch_with_advantage()
    eta = torch.tensor([0.5, 1.0, 4.0])
    vanilla = make_loss(gate="none", eta=eta, group_dims=1)
    bonus = make_loss(gate="none", eta=eta, group_dims=1, entropy_bonus="matched")
    mask = batch.get(("collector", "mask")).unsqueeze(-1)
    entropy = bonus.actor_network.get_dist(batch).entropy().unsqueeze(-1)
    beta = masked_mean(advantage.square(), mask, group_dims=1) / (2 * eta)
    expected = vanilla(batch.clone())["loss_actor"] - beta * masked_mean(entropy, mask, group_dims=1)
    out = bonus(batch.clone())
    torch.testing.assert_close(out["loss_actor"], expected.detach(), rtol=1e-5, atol=1e-6)
    out["loss_actor"].sum().backward()  # the bonus trains the policy: its gradient reaches the actor
    plain = vanilla(batch.clone())["loss_actor"].sum()
    plain.backward()
    bonus_grads = [p.grad for p in bonus.actor_network_params.values(True, True) if p.grad is not None]
    plain_grads = [p.grad for p in vanilla.actor_network_params.values(True, True) if p.grad is not None]
    assert any(not torch.allclose(a, b) for a, b in zip(bonus_grads, plain_grads))


@pytest.mark.parametrize("kwargs, message", [
    ({"surprisal_pairing": "random"}, "surprisal_pairing must be one of own, shuffled; got 'random'"),
    ({"entropy_bonus": 0.1}, "entropy_bonus must be one of none, matched; got 0.1"),
])
def test_bad_control_settings_are_refused_in_one_line(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_loss(**kwargs)

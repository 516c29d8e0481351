"""The scale-free temperature: eta in units of the batch's median |delight|."""

import pytest
import torch

from helpers import q_actor
from test_grouped_batches import LENGTHS, make_loss, member_episode, padded, with_advantage
from torchrl_delight import DelightDQNLoss, relative_temperature
from torchrl_delight.gate import apply_gate


def test_the_relative_temperature_is_eta_times_each_groups_masked_median_magnitude():
    chi = torch.tensor([[1.0, -3.0, 2.0, 100.0], [0.0, 0.0, 0.0, 0.0]])
    mask = torch.tensor([[True, True, True, False], [True, True, True, True]])
    eta = torch.tensor([2.0, 5.0])
    scaled = relative_temperature(chi, eta, mask, group_dims=1, floor=1e-3)
    torch.testing.assert_close(scaled, torch.tensor([2.0 * 2.0, 5.0 * 1e-3]))  # median |1, -3, 2| = 2; zeros: the floor
    assert relative_temperature(chi[0], 1.0) == 2.0  # no mask: the lower middle of 1, 2, 3, 100


def test_scaling_every_advantage_leaves_a_relative_gate_unchanged():
    batch = padded([member_episode(n, seed) for seed, n in enumerate(LENGTHS)])
    outputs = {}
    for temperature in ("absolute", "relative"):
        loss = make_loss(eta=torch.tensor([0.5, 1.0, 3.0]), group_dims=1, temperature=temperature)
        advantage = torch.randn(*batch.shape, 1, generator=torch.Generator().manual_seed(1))
        for scale in (1.0, 40.0):
            outputs[temperature, scale] = loss(with_advantage(batch, scale * advantage))
    for key in ("gate_mean", "gate_std", "gate_surprisal_corr"):
        torch.testing.assert_close(outputs["relative", 40.0][key], outputs["relative", 1.0][key])
    torch.testing.assert_close(outputs["relative", 40.0]["loss_actor"], 40 * outputs["relative", 1.0]["loss_actor"])
    assert not torch.allclose(outputs["absolute", 40.0]["gate_mean"], outputs["absolute", 1.0]["gate_mean"])


def test_a_dqn_loss_with_a_relative_temperature_gates_each_group_by_its_own_scale():
    from torchrl_delight.study.modules import make_q_network
    from torchrl_delight.study.replay import TransitionBuffer

    eta = torch.tensor([1.0, 2.0])
    loss = DelightDQNLoss(
        make_q_network(4, 2, 16, [0, 1]), eta=eta, group_dims=1, temperature="relative",
        action_space="categorical", delay_value=True,
    )
    chi = torch.rand(2, 16) * torch.tensor([[1.0], [50.0]])
    expected = apply_gate(chi, relative_temperature(chi, eta, group_dims=1), "sigmoid", 0.0)
    torch.testing.assert_close(loss.gate_weight(chi), expected)
    buffer = TransitionBuffer(50, 4, seeds=[0, 1])
    for t in range(30):
        for k in range(2):
            buffer.add(k, torch.randn(4).numpy(), t % 2, float(t % 3), torch.randn(4).numpy(), t % 7 == 6, False)
    out = loss(buffer.sample(16))
    assert out["loss"].shape == (2,) and torch.isfinite(out["loss"]).all()
    loss.temperature = "absolute"
    torch.testing.assert_close(loss.gate_weight(chi), apply_gate(chi, eta, "sigmoid", 0.0))


@pytest.mark.parametrize("kwargs, message", [
    ({"temperature": "scaled"}, "temperature must be one of absolute, relative; got 'scaled'"),
    ({"temperature_floor": 0.0}, "temperature_floor must be a finite positive number, got 0.0"),
    ({"temperature_floor": float("nan")}, "temperature_floor must be a finite positive number, got nan"),
])
def test_bad_temperature_settings_are_refused_in_one_line(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_loss(**kwargs)
    with pytest.raises(ValueError, match=message):
        DelightDQNLoss(q_actor(), **kwargs)
    loss = make_loss()
    with pytest.raises(ValueError, match=message):
        setattr(loss, *next(iter(kwargs.items())))

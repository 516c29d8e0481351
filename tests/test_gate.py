import math

import pytest
import torch

from torchrl_delight.gate import (
    check_gate_arguments,
    delight,
    delight_gate,
    gate_diagnostics,
    standardize,
    surprisal,
)


def test_surprisal_is_negative_log_prob_and_clips_both_sides():
    log_prob = torch.tensor([-0.1, -30.0, 2.5])
    assert torch.equal(surprisal(log_prob), torch.tensor([0.1, 30.0, -2.5]))
    assert torch.equal(surprisal(log_prob, clip=10.0), torch.tensor([0.1, 10.0, -2.5]))
    assert torch.equal(surprisal(log_prob, clip=1.0), torch.tensor([0.1, 1.0, -1.0]))


def test_sigmoid_gate_matches_formula_with_threshold():
    chi = torch.tensor([-2.0, 0.0, 0.5, 3.0])
    expected = 1 / (1 + torch.exp(-(chi - 0.5) / 0.7))
    torch.testing.assert_close(delight_gate(chi, eta=0.7, threshold=0.5), expected)


def test_hard_and_none_gates():
    chi = torch.tensor([-1.0, 0.0, 1e-6, 5.0])
    assert torch.equal(delight_gate(chi, kind="hard"), torch.tensor([0.0, 0.0, 1.0, 1.0]))
    assert torch.equal(delight_gate(chi, kind="hard", threshold=1.0), torch.tensor([0.0, 0.0, 0.0, 1.0]))
    assert torch.equal(delight_gate(chi, kind="none"), torch.ones(4))


def test_gate_limits_in_eta():
    chi = torch.tensor([-3.0, -0.2, 0.2, 3.0])
    torch.testing.assert_close(delight_gate(chi, eta=1e12), torch.full((4,), 0.5))
    torch.testing.assert_close(delight_gate(chi, eta=1e-6), delight_gate(chi, kind="hard"))


def test_gate_is_detached_even_when_chi_requires_grad():
    advantage = torch.randn(5, requires_grad=True)
    log_prob = torch.randn(5, requires_grad=True)
    weight = delight_gate(delight(advantage, surprisal(log_prob)))
    assert not weight.requires_grad


@pytest.mark.parametrize("kind", ["sigmoid", "hard", "none"])
def test_gate_finite_for_extreme_ratios(kind):
    chi = torch.tensor([-1e30, -3e38, 1e30, 3e38, 0.0])
    weight = delight_gate(chi, eta=1e-30, kind=kind)
    assert torch.isfinite(weight).all()
    assert ((weight >= 0) & (weight <= 1)).all()


def test_standardize_ignores_masked_entries():
    value = torch.tensor([1.0, 2.0, 3.0, float("nan")])
    mask = torch.tensor([True, True, True, False])
    result = standardize(value, mask)
    assert torch.isfinite(result).all()
    torch.testing.assert_close(result[:3].mean(), torch.tensor(0.0))
    torch.testing.assert_close(result[:3].pow(2).mean().sqrt(), torch.tensor(1.0), atol=1e-6, rtol=0)
    assert result[3] == 0


def test_diagnostics_means_respect_mask():
    weight = torch.tensor([0.2, 0.9, 0.0])
    chi = torch.tensor([-1.0, 2.0, 100.0])
    ell = torch.tensor([1.0, 3.0, 100.0])
    stats = gate_diagnostics(weight, chi, ell, mask=torch.tensor([True, True, False]))
    torch.testing.assert_close(stats["gate_mean"], torch.tensor(0.55))
    torch.testing.assert_close(stats["gate_kept_fraction"], torch.tensor(0.5))
    torch.testing.assert_close(stats["delight_mean"], torch.tensor(0.5))
    torch.testing.assert_close(stats["surprisal_mean"], torch.tensor(2.0))


def test_the_gates_spread_and_its_correlation_with_surprisal_are_the_masked_batchs():
    generator = torch.Generator().manual_seed(0)
    ell = torch.rand(2, 50, generator=generator) * 4
    weight = torch.sigmoid(torch.randn(2, 50, generator=generator) + ell)  # follows the surprisal, with noise
    mask = torch.rand(2, 50, generator=generator) < 0.8
    stats = gate_diagnostics(weight, weight * ell, ell, mask=mask, group_dims=1)
    for k in range(2):
        w, surprisals = weight[k][mask[k]].double(), ell[k][mask[k]].double()
        torch.testing.assert_close(stats["gate_std"][k].double(), w.std(correction=0), rtol=1e-5, atol=1e-7)
        expected = torch.corrcoef(torch.stack([w, surprisals]))[0, 1]
        torch.testing.assert_close(stats["gate_surprisal_corr"][k].double(), expected, rtol=1e-5, atol=1e-6)
    assert (stats["gate_surprisal_corr"] > 0.3).all()
    # Shuffling which weight goes with which surprisal keeps the spread and breaks the link.
    shuffled = gate_diagnostics(weight[0][torch.randperm(50, generator=generator)], weight[0], ell[0])
    torch.testing.assert_close(shuffled["gate_std"], gate_diagnostics(weight[0], weight[0], ell[0])["gate_std"])
    assert abs(float(shuffled["gate_surprisal_corr"])) < abs(float(stats["gate_surprisal_corr"][0]))


def test_a_constant_gate_has_no_spread_and_no_correlation():
    ell = torch.tensor([0.1, 2.0, 5.0, 0.7])
    stats = gate_diagnostics(torch.ones(4), ell, ell)  # the ungated baseline: w = 1 everywhere
    assert stats["gate_std"] == 0 and stats["gate_surprisal_corr"] == 0
    stats = gate_diagnostics(torch.sigmoid(ell), ell, torch.full((4,), 0.3))  # one surprisal for all terms
    assert stats["gate_std"] > 0 and stats["gate_surprisal_corr"] == 0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"eta": 0}, "eta must be a finite positive number, got 0"),
        ({"eta": -1.0}, "eta must be a finite positive number, got -1.0"),
        ({"eta": math.inf}, "eta must be a finite positive number, got inf"),
        ({"eta": math.nan}, "eta must be a finite positive number, got nan"),
        ({"eta": "1"}, "eta must be a finite positive number, got '1'"),
        ({"eta": True}, "eta must be a finite positive number, got True"),
        ({"gate": "soft"}, "gate must be one of sigmoid, hard, none; got 'soft'"),
        ({"threshold": math.inf}, "threshold must be a finite number, got inf"),
        ({"surprisal_clip": 0.0}, "surprisal_clip must be None or a finite positive number, got 0.0"),
        ({"surprisal_clip": -5}, "surprisal_clip must be None or a finite positive number, got -5"),
    ],
)
def test_bad_arguments_name_value_and_what_is_allowed(kwargs, message):
    with pytest.raises(ValueError) as info:
        check_gate_arguments(**kwargs)
    assert str(info.value) == message
    assert "\n" not in str(info.value)

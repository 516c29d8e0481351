"""MemberAdam: each member of a population's stacked parameters is stepped as its own torch Adam."""

from __future__ import annotations

import pytest
import torch

from torchrl_delight.study.trainers.optim import MemberAdam, clear_grads

MEMBERS = 3


def stacked_parameters(seed: int = 0) -> list[torch.nn.Parameter]:
    generator = torch.Generator().manual_seed(seed)
    return [torch.nn.Parameter(torch.randn(MEMBERS, *shape, generator=generator)) for shape in ((4, 8), (1, 8), (8, 2))]


def loss_of(params, x: torch.Tensor) -> torch.Tensor:
    """Each member's own loss of its own slices; their sum trains every member at once."""
    hidden = torch.baddbmm(params[1], x, params[0]).relu()
    return (hidden @ params[2]).square().mean((1, 2)) * torch.arange(1, MEMBERS + 1)


@pytest.mark.parametrize("fused", [True, False])
def test_each_member_steps_as_its_own_torch_adam_and_sitting_out_leaves_it_alone(fused):
    params = stacked_parameters()
    optimizer = MemberAdam([(params[:2], 3e-3), (params[2:], 1e-3)], MEMBERS, fused=fused)
    solos = [[torch.nn.Parameter(p.detach()[k].clone()) for p in params] for k in range(MEMBERS)]
    references = [
        torch.optim.Adam([{"params": solo[:2], "lr": 3e-3}, {"params": solo[2:], "lr": 1e-3}], fused=fused or None)
        for solo in solos
    ]
    generator = torch.Generator().manual_seed(1)
    schedule = [[True] * MEMBERS] * 3 + [[True, False, True], [False, True, True]] + [[True] * MEMBERS] * 3
    for active in schedule:
        x = torch.randn(MEMBERS, 16, 4, generator=generator)
        clear_grads(optimizer)
        loss_of(params, x).sum().backward()
        optimizer.step(active)
        for k, (solo, reference) in enumerate(zip(solos, references)):
            if not active[k]:
                continue
            reference.zero_grad()
            loss_of([p.unsqueeze(0).expand(MEMBERS, *p.shape) for p in solo], x)[k].backward()
            reference.step()
        for k, solo in enumerate(solos):
            for mine, theirs in zip(params, solo):
                torch.testing.assert_close(mine.detach()[k], theirs.detach(), rtol=1e-5, atol=1e-7)
    assert optimizer.counts == [7, 7, 8]


def test_the_whole_tensor_step_is_bitwise_the_per_member_step():
    x = torch.randn(MEMBERS, 16, 4, generator=torch.Generator().manual_seed(2))
    populations = []
    for _ in range(2):
        params = stacked_parameters()
        optimizer = MemberAdam([(params, 1e-2)], MEMBERS)
        loss_of(params, x).sum().backward()
        populations.append((params, optimizer))
    (whole, together), (sliced, one_by_one) = populations
    together.step()  # every member, equal counts: one call on the whole tensors
    for k in range(MEMBERS):  # one member per call: each on its own slices
        one_by_one.step([j == k for j in range(MEMBERS)])
    assert together.counts == one_by_one.counts == [1] * MEMBERS
    assert all(torch.equal(a, b) for a, b in zip(whole, sliced))


def test_a_member_state_round_trips_into_another_population():
    params = stacked_parameters()
    optimizer = MemberAdam([(params, 1e-2)], MEMBERS)
    for _ in range(2):
        clear_grads(optimizer)
        loss_of(params, torch.randn(MEMBERS, 8, 4)).sum().backward()
        optimizer.step([True, False, True])
    other = MemberAdam([(stacked_parameters(5), 1e-2)], MEMBERS)
    other.load_member_state(1, optimizer.member_state(2))
    assert other.counts == [0, 2, 0]
    for a, b in zip(other.member_state(1)["exp_avg"], optimizer.member_state(2)["exp_avg"]):
        assert torch.equal(a, b)


def test_bad_arguments_are_refused():
    params = stacked_parameters()
    with pytest.raises(ValueError, match="every parameter must lead with the 2 members, got shape"):
        MemberAdam([(params, 1e-2)], 2)
    with pytest.raises(ValueError, match="active must give one flag per member"):
        MemberAdam([(params, 1e-2)], MEMBERS).step([True])

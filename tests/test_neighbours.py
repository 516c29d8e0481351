"""A member's numbers do not depend on its neighbours, bitwise: the stacked networks, the
optimizer and the gradient clipping give member k the numbers of its solo run whatever the
population's size, and a policy-gradient batch's padding (rows of zeros after a member's
episodes) changes none of them. The whole runs: tests/test_population.py, tests/test_continuous.py."""

from __future__ import annotations

import pytest
import torch

from torchrl_delight.study.collectors.episodes import padded_horizon
from torchrl_delight.study.modules import ROW_BLOCK, StackedMLP, row_blocks, stacked_linear
from torchrl_delight.study.trainers.optim import MemberAdam, clear_grads, clip_member_grad_norms

POPULATIONS = (1, 3, 16)


def mlp_numbers(n_in: int, n_out: int, members: int, rows: int, x: torch.Tensor, upstream: torch.Tensor):
    """Member 0 (seed 5) of a ``members``-member network, its batch ``x`` padded with zero rows to ``rows``:
    its output on its own rows and every parameter's gradient (a loss upstream of the output)."""
    net = StackedMLP(n_in, 128, n_out, [5] + list(range(100, 100 + members - 1)))
    batch = torch.zeros(members, rows, n_in)
    batch[0, : len(x)] = x
    batch[1:] = torch.randn(members - 1, rows, n_in, generator=torch.Generator().manual_seed(members))
    weights = torch.zeros(members, rows, n_out)
    weights[0, : len(x)] = upstream
    weights[1:] = 1.0
    out = net(batch)
    (out * weights).sum().backward()
    return [out[0, : len(x)].detach()] + [p.grad[0] for p in net.parameters()]


@pytest.mark.parametrize("n_in, n_out", [(4, 2), (4, 1), (24, 12)])
@pytest.mark.parametrize("length", [1, 23, 238])
def test_a_members_outputs_and_gradients_do_not_depend_on_its_neighbours_or_its_padding(n_in, n_out, length):
    generator = torch.Generator().manual_seed(length)
    x, upstream = torch.randn(length, n_in, generator=generator), torch.randn(length, n_out, generator=generator)
    alone = mlp_numbers(n_in, n_out, 1, padded_horizon(length), x, upstream)
    for members in POPULATIONS:
        for extra_blocks in (0, 1, 7):  # the group's longest episode is longer than this member's
            rows = padded_horizon(length) + extra_blocks * ROW_BLOCK
            numbers = mlp_numbers(n_in, n_out, members, rows, x, upstream)
            assert all(torch.equal(a, b) for a, b in zip(alone, numbers)), (members, rows)


def test_the_padded_horizon_is_a_whole_number_of_row_blocks_past_the_longest_episode():
    assert [padded_horizon(n) for n in (0, 1, ROW_BLOCK, ROW_BLOCK + 1)] == [ROW_BLOCK, ROW_BLOCK, ROW_BLOCK, 2 * ROW_BLOCK]


def adam_and_clip(members: int, steps: int = 4):
    """Member 0 (its own numbers, the same in every population) stepped ``steps`` times among
    ``members - 1`` others: clipped gradients, then Adam. Shapes with few elements a member
    (a one-output layer's bias) included."""
    shapes = [(128, 4), (1, 128), (2, 128), (1, 2), (128, 3), (1, 128), (1, 128), (1, 1), (3,)]  # an actor and a critic
    generator = torch.Generator().manual_seed(0)
    own = [torch.randn(*shape, generator=generator) for shape in shapes]
    params = []
    for value in own:
        stacked = torch.randn(members, *value.shape, generator=torch.Generator().manual_seed(members))
        stacked[0] = value
        params.append(torch.nn.Parameter(stacked))
    optimizer = MemberAdam([(params, 1e-2)], members)
    norms = []
    for step in range(steps):
        clear_grads(optimizer)
        targets = torch.Generator().manual_seed(step)
        sum(((p - torch.randn(p.shape[1:], generator=targets)) ** 2).sum() * (step + 1) for p in params).backward()
        norms.append(clip_member_grad_norms(params, max_norm=0.5)[0])
        optimizer.step()
    return [p.detach()[0] for p in params] + [optimizer.exp_avg_sq[p][0] for p in params] + norms


def test_a_members_clipped_adam_steps_do_not_depend_on_its_neighbours():
    alone = adam_and_clip(1)
    for members in POPULATIONS[1:]:
        assert all(torch.equal(a, b) for a, b in zip(alone, adam_and_clip(members))), members


@pytest.mark.parametrize("n_in, n_out", [(128, 2), (128, 6), (4, 128), (24, 12)])
@pytest.mark.parametrize("rows", [1, 64, 192])
def test_stacked_linear_gradients_are_autograds_own(n_in, n_out, rows):
    # Its own backward sums the weight gradient in another order (and in row blocks): the same
    # numbers to rounding, and bitwise for two outputs, where both orders add the same terms.
    generator = torch.Generator().manual_seed(rows)
    x = torch.randn(3, rows, n_in, generator=generator, requires_grad=True)
    weight = torch.randn(3, n_out, n_in, generator=generator, requires_grad=True)
    bias = torch.randn(3, 1, n_out, generator=generator, requires_grad=True)
    upstream = torch.randn(3, rows, n_out, generator=generator)
    ours = torch.autograd.grad((stacked_linear(x, weight, bias) * upstream).sum(), (x, weight, bias))
    reference = torch.autograd.grad((torch.baddbmm(bias, x, weight.mT) * upstream).sum(), (x, weight, bias))
    for a, b in zip(ours, reference):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
    if n_out == 2 and row_blocks(rows) == 1:
        assert all(torch.equal(a, b) for a, b in zip(ours, reference))

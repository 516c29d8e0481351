"""LeanAdam: the same optimizer as torch's fused Adam, step for step, with a cheaper step."""

from __future__ import annotations

import copy

import pytest
import torch
from torch import nn

from torchrl_delight.study.trainers import optim as lean_optim
from torchrl_delight.study.trainers.optim import LeanAdam


def small_net(seed: int = 0) -> nn.Module:
    torch.manual_seed(seed)
    return nn.Sequential(nn.Linear(4, 16), nn.ReLU(), nn.Linear(16, 2))


def groups(net: nn.Module) -> list[dict]:
    first, second = net[0], net[2]
    return [
        {"params": list(first.parameters()), "lr": 3e-3, "weight_decay": 0.1},
        {"params": list(second.parameters()), "lr": 1e-3, "maximize": True, "betas": (0.8, 0.95)},
    ]


def train(net: nn.Module, optimizer, steps: int, seed: int = 1, freeze_bias_every: int = 0) -> None:
    generator = torch.Generator().manual_seed(seed)
    for step in range(steps):
        x = torch.randn(32, 4, generator=generator)
        optimizer.zero_grad()
        net(x).square().mean().backward()
        if freeze_bias_every and step % freeze_bias_every == 0:
            net[2].bias.grad = None  # a parameter without a gradient this step is left alone
        optimizer.step()


def torch_fused_adam(params, **kwargs) -> torch.optim.Adam:
    return torch.optim.Adam(params, fused=True, **kwargs)


def same_parameters(a: nn.Module, b: nn.Module) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a.parameters(), b.parameters()))


def test_steps_are_bitwise_those_of_torch_fused_adam():
    ours_net, torch_net = small_net(), small_net()
    ours, reference = LeanAdam(groups(ours_net)), torch_fused_adam(groups(torch_net))
    train(ours_net, ours, 40, freeze_bias_every=3)
    train(torch_net, reference, 40, freeze_bias_every=3)
    assert same_parameters(ours_net, torch_net)
    ours_state, torch_state = ours.state_dict(), reference.state_dict()
    assert ours_state["param_groups"] == torch_state["param_groups"]
    for index, entries in torch_state["state"].items():
        for key, value in entries.items():
            assert torch.equal(ours_state["state"][index][key], value), (index, key)


def test_the_direct_step_runs_after_the_first(monkeypatch):
    calls = []
    standard = lean_optim._adam_step
    monkeypatch.setattr(lean_optim, "_adam_step", lambda *args: calls.append(1) or standard(*args))
    net = small_net()
    train(net, LeanAdam(groups(net)), 5)  # two groups, with weight decay, maximize and own betas
    assert len(calls) == 1  # the first step creates the state; the other four are direct


def test_a_learning_rate_changed_between_steps_is_used():
    ours_net, torch_net = small_net(), small_net()
    ours, reference = LeanAdam(ours_net.parameters()), torch_fused_adam(torch_net.parameters())
    for optimizer in (ours, reference):
        scheduler = torch.optim.lr_scheduler.StepLR(optimizer, step_size=1, gamma=0.5)
        net = ours_net if optimizer is ours else torch_net
        for _ in range(4):
            train(net, optimizer, 2)
            scheduler.step()
    assert same_parameters(ours_net, torch_net)


def warmed_up(optimizer_class):
    net = small_net()
    optimizer = optimizer_class(net.parameters())
    train(net, optimizer, 10)
    return net, copy.deepcopy(optimizer.state_dict())  # load_state_dict keeps the tensors it is given


@pytest.mark.parametrize("source, target", [(torch_fused_adam, LeanAdam), (LeanAdam, torch_fused_adam)])
def test_state_moves_between_torch_fused_adam_and_lean_adam(source, target):
    start, state = warmed_up(source)
    nets = []
    for optimizer_class in (target, source):
        net = copy.deepcopy(start)
        optimizer = optimizer_class(net.parameters())
        optimizer.load_state_dict(copy.deepcopy(state))
        train(net, optimizer, 10, seed=2)
        nets.append(net)
    assert same_parameters(*nets)


def test_a_state_saved_by_unfused_adam_loads_fused_and_steps_directly(monkeypatch):
    start, state = warmed_up(torch.optim.Adam)  # torch's default: not fused
    ours_net, torch_net = copy.deepcopy(start), copy.deepcopy(start)
    ours, reference = LeanAdam(ours_net.parameters()), torch.optim.Adam(torch_net.parameters())
    ours.load_state_dict(copy.deepcopy(state))
    reference.load_state_dict(copy.deepcopy(state))
    assert all(group["fused"] for group in ours.param_groups)
    calls = []
    monkeypatch.setattr(lean_optim, "_adam_step", lambda *args: calls.append(1))
    train(ours_net, ours, 10, seed=2)
    train(torch_net, reference, 10, seed=2)
    assert calls == []
    for a, b in zip(ours_net.parameters(), torch_net.parameters()):
        torch.testing.assert_close(a, b)  # fused and per-tensor kernels round differently


def test_step_hooks_and_closures_still_work():
    net = small_net()
    optimizer = LeanAdam(net.parameters())
    train(net, optimizer, 2)
    seen = []
    optimizer.register_step_pre_hook(lambda *args: seen.append("pre"))
    optimizer.register_step_post_hook(lambda *args: seen.append("post"))
    train(net, optimizer, 2)
    assert seen == ["pre", "post", "pre", "post"]

    def closure():
        optimizer.zero_grad()
        loss = net(torch.ones(2, 4)).sum()
        loss.backward()
        return loss

    before = [p.detach().clone() for p in net.parameters()]
    assert isinstance(optimizer.step(closure), torch.Tensor)
    assert all(not torch.equal(a, b) for a, b in zip(before, net.parameters()))


def test_positional_options_are_adams():
    net = small_net()
    optimizer = LeanAdam(net.parameters(), 0.05, (0.5, 0.6))
    assert optimizer.param_groups[0]["lr"] == 0.05 and optimizer.param_groups[0]["betas"] == (0.5, 0.6)


def test_a_group_option_the_direct_step_does_not_cover_falls_back_to_torch():
    ours_net, torch_net = small_net(), small_net()
    ours = LeanAdam(ours_net.parameters(), amsgrad=True)
    reference = torch_fused_adam(torch_net.parameters(), amsgrad=True)
    train(ours_net, ours, 10)
    train(torch_net, reference, 10)
    assert same_parameters(ours_net, torch_net)


@pytest.mark.parametrize("option", [{"foreach": True}, {"fused": False}])
def test_asking_for_an_unfused_lean_adam_is_refused(option):
    (name, value), = option.items()
    with pytest.raises(ValueError, match=f"always fused; got {name}={value}"):
        LeanAdam(small_net().parameters(), **option)


def test_train_py_steps_lean_adam_when_fused_and_torch_adam_otherwise():
    from torchrl_delight.study.trainers.optim import make_adam

    net = small_net()
    fused = make_adam([(net[0].parameters(), 1e-3), (net[2].parameters(), 3e-4)], fused=True)
    plain = make_adam([(net.parameters(), 1e-3)], fused=False)
    assert type(fused) is LeanAdam and [g["lr"] for g in fused.param_groups] == [1e-3, 3e-4]
    assert type(plain) is torch.optim.Adam and not plain.param_groups[0]["fused"]

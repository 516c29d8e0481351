import copy

import pytest
import torch
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictPrioritizedReplayBuffer
from torchrl.data import OneHot as OneHotSpec
from torchrl.modules import QValueActor
from torchrl.objectives import DQNLoss, SoftUpdate, ValueEstimators

from helpers import N_ACT, N_OBS, params_of, q_actor, transitions
from torchrl_delight import DelightDQNLoss

GAMMA = 0.9


def build(loss_class, network, **kwargs):
    kwargs.setdefault("delay_value", True)
    loss = loss_class(network, action_space="categorical", **kwargs)
    loss.make_value_estimator(gamma=GAMMA)
    return loss


def perturb_target(loss):
    with torch.no_grad():
        for value in loss.target_value_network_params.values(True, True):
            value.add_(0.1 * torch.randn_like(value))


@pytest.mark.parametrize("double_dqn, delay_value", [(False, False), (False, True), (True, True)])
def test_no_gate_reproduces_dqn_loss(double_dqn, delay_value):
    network = q_actor()
    vanilla = build(DQNLoss, copy.deepcopy(network), double_dqn=double_dqn, delay_value=delay_value)
    gated = build(DelightDQNLoss, network, gate="none", double_dqn=double_dqn, delay_value=delay_value)
    if delay_value:
        perturb_target(vanilla)
        gated.target_value_network_params.update(vanilla.target_value_network_params.clone())
    assert_same_update(gated, vanilla, transitions(batch=32, one_hot=False))


def assert_same_update(loss, reference, batch):
    """Both losses on copies of ``batch`` give the same loss, priorities and gradients; returns both outputs."""
    mine, theirs = batch.clone(), batch.clone()
    out, out_reference = loss(mine), reference(theirs)
    torch.testing.assert_close(out["loss"], out_reference["loss"])
    torch.testing.assert_close(mine["td_error"], theirs["td_error"])
    out["loss"].backward()
    out_reference["loss"].backward()
    for a, b in zip(loss.parameters(), reference.parameters()):
        torch.testing.assert_close(a.grad, b.grad)
    return out, out_reference


def hand_loss(loss, batch, eta, double_dqn):
    """mean(sigmoid(|delta| * l / eta) * delta^2) with the networks called directly."""
    online = loss.value_network.module[0].module
    target = copy.deepcopy(online)
    target.load_state_dict(
        {k.replace("module.0.module.", ""): v for k, v in loss.target_value_network_params.flatten_keys(".").items()}
    )
    q = online(batch["observation"])
    action = batch["action"]
    q_taken = q.gather(-1, action.unsqueeze(-1)).squeeze(-1)
    with torch.no_grad():
        next_obs = batch["next", "observation"]
        if double_dqn:
            next_value = target(next_obs).gather(-1, online(next_obs).argmax(-1, keepdim=True)).squeeze(-1)
        else:
            next_value = target(next_obs).max(-1).values
        not_terminal = (~batch["next", "terminated"].squeeze(-1)).float()
        y = batch["next", "reward"].squeeze(-1) + GAMMA * not_terminal * next_value
    delta = q_taken - y
    ell = -torch.log_softmax(q.detach(), -1).gather(-1, action.unsqueeze(-1)).squeeze(-1)
    weight = torch.sigmoid(delta.detach().abs() * ell / eta)
    return (weight * delta.pow(2)).mean(), delta.detach()


@pytest.mark.parametrize("double_dqn", [False, True])
def test_loss_matches_hand_computed_formula(double_dqn):
    loss = build(DelightDQNLoss, q_actor(), eta=0.3, double_dqn=double_dqn)
    perturb_target(loss)
    batch = transitions(batch=32, one_hot=False)
    expected, delta = hand_loss(loss, batch, eta=0.3, double_dqn=double_dqn)
    out = loss(batch)
    torch.testing.assert_close(out["loss"], expected)
    torch.testing.assert_close(batch["td_error"].squeeze(-1), delta.pow(2))
    params = list(loss.value_network_params.values(True, True))
    got = torch.autograd.grad(out["loss"], params)
    want = torch.autograd.grad(hand_loss(loss, batch, eta=0.3, double_dqn=double_dqn)[0], params)
    for a, b in zip(got, want):
        torch.testing.assert_close(a, b)


def test_one_hot_actions_match_categorical():
    network = q_actor()
    categorical = build(DelightDQNLoss, network, double_dqn=True)
    one_hot_net = QValueActor(network.module[0].module, in_keys=["observation"], spec=OneHotSpec(N_ACT))
    one_hot = DelightDQNLoss(one_hot_net, double_dqn=True, delay_value=True, action_space="one-hot")
    one_hot.make_value_estimator(gamma=GAMMA)
    batch = transitions(batch=16, one_hot=False)
    batch_one_hot = batch.clone()
    batch_one_hot["action"] = nn.functional.one_hot(batch["action"], N_ACT)
    torch.testing.assert_close(categorical(batch)["loss"], one_hot(batch_one_hot)["loss"])


def test_prioritized_replay_step_updates_priorities_and_uses_importance_weights():
    loss = build(DelightDQNLoss, q_actor(), double_dqn=True)
    buffer = TensorDictPrioritizedReplayBuffer(
        alpha=0.7, beta=0.5, storage=LazyTensorStorage(100), batch_size=32, priority_key="td_error"
    )
    buffer.extend(transitions(batch=100, one_hot=False))
    before = buffer._sampler._sum_tree.query(0, 100)
    sample = buffer.sample()
    assert "priority_weight" in sample.keys()
    out = loss(sample)
    out["loss"].backward()
    buffer.update_tensordict_priority(sample)
    after = buffer._sampler._sum_tree.query(0, 100)
    assert after != pytest.approx(before)

    unweighted = sample.exclude("priority_weight")
    per_sample = build(DelightDQNLoss, q_actor(), double_dqn=True, reduction="none")
    per_sample.load_state_dict(loss.state_dict())
    values = per_sample(unweighted)["loss"].detach()
    weights = sample["priority_weight"]
    torch.testing.assert_close(out["loss"].detach(), (values * weights).sum() / weights.sum())


def test_td_lambda_estimator_is_supported():
    vanilla = build(DQNLoss, q_actor(), double_dqn=True)
    gated = build(DelightDQNLoss, copy.deepcopy(vanilla.value_network), gate="none", double_dqn=True)
    gated.load_state_dict(vanilla.state_dict())
    for loss in (vanilla, gated):
        loss.make_value_estimator(ValueEstimators.TDLambda, gamma=GAMMA, lmbda=0.8)
    batch = transitions(batch=12, one_hot=False)
    torch.testing.assert_close(gated(batch.clone())["loss"], vanilla(batch.clone())["loss"])


def test_plain_nn_module_is_accepted_like_dqn_loss():
    loss = DelightDQNLoss(nn.Linear(N_OBS, N_ACT), action_space="categorical", delay_value=True)
    loss.make_value_estimator(gamma=GAMMA)
    out = loss(transitions(batch=8, one_hot=False))
    assert torch.isfinite(out["loss"]) and 0 <= out["entropy"] <= torch.log(torch.tensor(float(N_ACT)))


def test_extreme_inputs_give_finite_loss_and_gradients():
    loss = build(DelightDQNLoss, q_actor(), eta=1e-6, double_dqn=True)
    batch = transitions(batch=16, one_hot=False)
    batch["next", "reward"] = torch.tensor([1e6, -1e6] * 8).unsqueeze(-1)
    with torch.no_grad():
        loss.value_network_params["module", "0", "module", "2", "bias"].copy_(torch.tensor([1e4, 0.0, 0.0]))
    out = loss(batch)
    assert all(torch.isfinite(value) for value in out.values())
    out["loss"].backward()
    assert all(torch.isfinite(p.grad).all() for p in loss.parameters())


def test_gate_changes_loss_and_eta_is_settable():
    loss = build(DelightDQNLoss, q_actor(), eta=1.0)
    batch = transitions(batch=16, one_hot=False)
    gated = loss(batch.clone())
    loss.eta = 1e12
    halved = loss(batch.clone())
    loss.gate = "none"
    vanilla = loss(batch.clone())
    torch.testing.assert_close(halved["loss"], 0.5 * vanilla["loss"])
    assert gated["gate_mean"] > 0.5 and vanilla["gate_mean"] == 1


def test_optimizer_step_changes_parameters():
    loss = build(DelightDQNLoss, q_actor())
    before = params_of(loss)
    optimizer = torch.optim.Adam(loss.parameters(), lr=1e-2)
    loss(transitions(batch=16, one_hot=False))["loss"].backward()
    optimizer.step()
    assert all(not torch.equal(a, b) for a, b in zip(before, params_of(loss)))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"eta": float("inf")}, "eta must be a finite positive number, got inf"),
        ({"gate": "Sigmoid"}, "gate must be one of sigmoid, hard, none; got 'Sigmoid'"),
        ({"threshold": "0"}, "threshold must be a finite number, got '0'"),
        ({"diagnostics": 1}, "diagnostics must be True or False, got 1"),
    ],
)
def test_bad_construction_arguments(kwargs, message):
    with pytest.raises(ValueError) as info:
        DelightDQNLoss(q_actor(), action_space="categorical", **kwargs)
    assert str(info.value) == message


@pytest.mark.parametrize("loss_function", ["l1", "smooth_l1"])
def test_other_loss_functions_match_dqn_loss_without_gate(loss_function):
    network = q_actor()
    vanilla = build(DQNLoss, copy.deepcopy(network), double_dqn=True, loss_function=loss_function)
    gated = build(DelightDQNLoss, network, gate="none", double_dqn=True, loss_function=loss_function)
    batch = transitions(batch=32, one_hot=False)
    batch["next", "reward"] *= 5  # large TD errors, so smooth_l1 differs from l2
    torch.testing.assert_close(gated(batch.clone())["loss"], vanilla(batch.clone())["loss"])


def test_set_keys_reads_custom_action_reward_and_priority_keys():
    network = q_actor()
    plain = build(DelightDQNLoss, copy.deepcopy(network), double_dqn=True)
    custom = build(DelightDQNLoss, network, double_dqn=True)
    custom.load_state_dict(plain.state_dict())
    custom.set_keys(action="act", reward="rew", priority="prio")
    batch = transitions(batch=16, one_hot=False)
    renamed = batch.clone()
    renamed.rename_key_("action", "act")
    renamed.rename_key_(("next", "reward"), ("next", "rew"))
    torch.testing.assert_close(custom(renamed)["loss"], plain(batch)["loss"])
    torch.testing.assert_close(renamed["prio"], batch["td_error"])
    assert "act" in custom.in_keys and ("next", "rew") in custom.in_keys


def test_diagnostics_off_gives_the_same_loss_priorities_and_gradients():
    network = q_actor()
    with_diagnostics = build(DelightDQNLoss, network, double_dqn=True)
    without = build(DelightDQNLoss, copy.deepcopy(network), double_dqn=True, diagnostics=False)
    batch = transitions(batch=32, one_hot=False)
    out_without, out_with = assert_same_update(without, with_diagnostics, batch)
    assert set(out_with.keys()) == set(with_diagnostics.out_keys) == {"loss", *DelightDQNLoss.diagnostic_keys}
    assert list(out_without.keys()) == without.out_keys == ["loss"]
    without.diagnostics = True  # switched per call, as a training loop that logs some updates does
    assert set(without(batch.clone()).keys()) == set(out_with.keys())


@pytest.mark.parametrize("hook", ["forward on the inner network", "full backward on the inner network", "global forward"])
def test_networks_are_called_through_their_tensordict_interface_so_every_hook_runs(hook):
    loss = build(DelightDQNLoss, q_actor(), eta=0.3, double_dqn=True)
    perturb_target(loss)
    reference = copy.deepcopy(loss)
    inner = loss.value_network.module[0].module
    calls = []
    if hook == "forward on the inner network":
        handle = inner.register_forward_hook(lambda module, *args: calls.append(module))
    elif hook == "full backward on the inner network":
        handle = inner.register_full_backward_hook(lambda module, *args: calls.append(module))
    else:
        handle = torch.nn.modules.module.register_module_forward_hook(lambda module, *args: calls.append(module))
    try:
        batch = transitions(batch=16, one_hot=False)
        out = loss(batch.clone())
        out["loss"].backward()
    finally:
        handle.remove()
    # Q(s), Q(s') and the target's Q(s'), each through the network's call (one backward, through Q(s)).
    assert sum(module is inner for module in calls) == (1 if "backward" in hook else 3)
    out_reference = reference(batch.clone())
    out_reference["loss"].backward()
    torch.testing.assert_close(out["loss"], out_reference["loss"])
    for a, b in zip(loss.parameters(), reference.parameters()):
        torch.testing.assert_close(a.grad, b.grad)


# The study's DQN loss (train.py's): the library loss's numbers, with its networks evaluated from their weights.

def study_pair(members: int, **kwargs):
    """The library's loss and the study's on copies of one study Q-network of ``members``, a perturbed
    target (the same in both), and a ``[members, 24]`` batch from the study's replay."""
    from torchrl_delight.study.modules import make_q_network
    from torchrl_delight.study.replay import TransitionBuffer
    from torchrl_delight.study.trainers.losses import StudyDQNLoss

    network = make_q_network(N_OBS, N_ACT, 16, list(range(members)))
    kwargs = {"double_dqn": True, "delay_value": True, "group_dims": 1, "action_space": "categorical", **kwargs}
    library, study = DelightDQNLoss(copy.deepcopy(network), **kwargs), StudyDQNLoss(network, **kwargs)
    for loss in (library, study):
        loss.make_value_estimator(gamma=GAMMA)
    perturb_target(library)
    study.target_value_network_params.update_(library.target_value_network_params)
    buffer = TransitionBuffer(100, N_OBS, seeds=list(range(members)))
    generator = torch.Generator().manual_seed(1)
    for t in range(60):
        for k in range(members):
            obs, next_obs = torch.randn(2, N_OBS, generator=generator).numpy()
            buffer.add(k, obs, t % N_ACT, float(t % 4) - 1.5, next_obs, t % 9 == 8, t % 13 == 12)
    return library, study, buffer.sample(24)


def assert_same_outputs_and_gradients(loss, reference, batch):
    """Every output entry, the priorities and the gradients of the summed loss agree; returns both outputs."""
    mine, theirs = batch.clone(), batch.clone()
    out, out_reference = loss(mine), reference(theirs)
    assert list(out.keys()) == list(out_reference.keys())
    for key in out.keys():
        torch.testing.assert_close(out[key], out_reference[key], msg=key)
    torch.testing.assert_close(mine["td_error"], theirs["td_error"])
    out["loss"].sum().backward()
    out_reference["loss"].sum().backward()
    for a, b in zip(loss.parameters(), reference.parameters()):
        torch.testing.assert_close(a.grad, b.grad)
    return out, out_reference


@pytest.mark.parametrize("members", [1, 3])
@pytest.mark.parametrize("settings", [
    {}, {"double_dqn": False}, {"double_dqn": False, "delay_value": False}, {"diagnostics": False},
    {"gate": ["sigmoid", "none", "hard"], "threshold": torch.tensor([0.0, 0.0, 0.3])},
    {"temperature": "relative", "loss_function": "smooth_l1"},
])
def test_the_study_loss_gives_the_library_losses_diagnostics_and_gradients(members, settings):
    if isinstance(settings.get("gate"), list):  # one kind and threshold per member
        settings = {"gate": settings["gate"][:members], "threshold": settings["threshold"][:members]}
    library, study, batch = study_pair(members, eta=torch.linspace(0.5, 2.0, members), **settings)
    assert_same_outputs_and_gradients(study, library, batch)


def test_the_study_loss_follows_target_updates_optimizer_steps_and_a_td_lambda_estimator():
    library, study, batch = study_pair(2, eta=torch.ones(2))
    updaters = [SoftUpdate(loss, eps=0.5) for loss in (library, study)]
    optimizers = [torch.optim.SGD(loss.parameters(), lr=0.1) for loss in (library, study)]
    for _ in range(2):
        for loss, updater, optimizer in zip((library, study), updaters, optimizers):
            optimizer.zero_grad()
            loss(batch.clone())["loss"].sum().backward()
            optimizer.step()
            updater.step()
    for loss in (library, study):
        loss.zero_grad()
    assert_same_outputs_and_gradients(study, library, batch)
    for loss in (library, study):
        loss.zero_grad()
        loss.make_value_estimator(ValueEstimators.TDLambda, gamma=GAMMA, lmbda=0.8)
    assert_same_outputs_and_gradients(study, library, batch)


def test_the_study_loss_uses_prioritized_weights_as_the_library_loss_does():
    library, study, batch = study_pair(1, eta=torch.ones(1))
    batch.set("priority_weight", torch.rand(1, 24, generator=torch.Generator().manual_seed(3)) + 0.5)
    out, _ = assert_same_outputs_and_gradients(study, library, batch)
    assert not torch.allclose(out["loss"], study(batch.exclude("priority_weight"))["loss"])


def test_a_copy_of_the_study_loss_trains_its_own_parameters_and_target():
    _, study, batch = study_pair(2, eta=torch.ones(2))
    twin = copy.deepcopy(study)
    out, out_twin = study(batch.clone()), twin(batch.clone())
    torch.testing.assert_close(out["loss"], out_twin["loss"])
    out_twin["loss"].sum().backward()
    assert all(p.grad is None for p in study.parameters()) and all(p.grad is not None for p in twin.parameters())
    with torch.no_grad():
        for value in twin.target_value_network_params.values(True, True):
            value.zero_()
    assert not torch.allclose(twin(batch.clone())["loss"], study(batch.clone())["loss"])


def test_the_study_losss_td0_target_is_the_estimators_computed_directly():
    _, study, batch = study_pair(2, eta=torch.ones(2))
    next_value = torch.randn(2, 24, 1)
    next_value[0, 0] = float("inf")  # a terminal transition bootstraps 0 from any value
    batch.get(("next", "terminated"))[0, 0] = True
    expected = study.value_estimator.value_estimate(batch, next_value=next_value.nan_to_num(posinf=0.0))
    torch.testing.assert_close(study.td_target(batch, next_value.clone()), expected)
    calls = []
    original = type(study.value_estimator).value_estimate
    type(study.value_estimator).value_estimate = lambda self, *a, **k: calls.append(1) or original(self, *a, **k)
    try:
        study(batch.clone())
    finally:
        type(study.value_estimator).value_estimate = original
    assert calls == []  # computed directly

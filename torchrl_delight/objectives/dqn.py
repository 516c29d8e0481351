"""DQN with the delight gate on each squared TD error."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import dispatch
from torchrl.objectives import DQNLoss
from torchrl.objectives.utils import distance_loss

from torchrl_delight.objectives.common import DIAGNOSTIC_KEYS, GateSettings, group_reduce
from torchrl_delight.gate import check_gate_arguments, delight, gate_diagnostics, surprisal


class DelightDQNLoss(GateSettings, DQNLoss):
    r"""Delightful DQN: DQN whose per-transition loss is weighted by a delight gate.

    With TD error :math:`\delta = Q_\theta(s, a) - y` (``y`` the value estimator's
    target; double DQN and TD(0) by default in the study), the surprisal of the
    taken action under a softmax over Q-values, and the delight:

    .. math::

        \ell = -\log \operatorname{softmax}(Q_\theta(s, \cdot))_a, \qquad
        \chi = |\delta| \, \ell, \qquad
        w = \sigma\!\left(\frac{\chi - \lambda}{\eta}\right),

        \mathcal{L} = \frac{1}{|B|} \sum_{(s, a, r, s') \in B} w \, \delta^2

    (with ``loss_function="l2"``; other loss functions replace ``delta^2``). With TD(0)
    and double DQN, :math:`y = r + \gamma (1 - \text{terminated})\, Q_{\bar\theta}(s', \arg\max_{a'}
    Q_\theta(s', a'))`, ``Q_bar`` the target network (without double DQN, the target's own
    maximum :math:`\max_{a'} Q_{\bar\theta}(s', a')`). ``y`` and ``w`` carry no gradient.
    With a prioritized buffer the buffer's importance weights reduce the loss as in
    :class:`~torchrl.objectives.DQNLoss`, and ``delta^2`` is written to the ``priority``
    key for ``update_tensordict_priority``.

    Args:
        value_network: a :class:`~torchrl.modules.QValueActor` or an ``nn.Module``
            mapping observations to action values, as for ``DQNLoss``.

    Keyword Args:
        eta (float): gate temperature, finite and positive. Defaults to 1.
        gate (str): ``"sigmoid"``, ``"hard"`` or ``"none"`` (plain DQN).
        threshold (float): shift ``lambda`` of the gate. Defaults to 0.
        temperature (str), temperature_floor (float): ``"absolute"`` (the default: the
            temperature is ``eta``) or ``"relative"`` (``eta`` times the batch's median
            ``|chi|``, at least ``temperature_floor``), as for
            :class:`~torchrl_delight.objectives.DelightReinforceLoss`.
        diagnostics (bool): also return the diagnostics below. Defaults to ``True``;
            settable between calls. They cost a few percent of a small network's
            update, so a training loop may switch them on only for the updates it logs.
        group_dims (int): leading batch dimensions that index independent groups
            (ensemble members, a population of runs): each group's loss and
            diagnostics are its own batch's means (shape ``batch_size[:group_dims]``;
            sum the losses to train every group at once), ``eta``/``threshold`` may be
            tensors of that shape and ``gate`` a list of kinds, one per group
            (Delightful DQN and DQN side by side). Defaults to 0.
        **kwargs: passed to :class:`~torchrl.objectives.DQNLoss`
            (``double_dqn``, ``delay_value``, ``action_space``, ``loss_function``, ...).

    The output holds ``loss`` (the key ``DQNLoss`` uses) and detached diagnostics:
    ``gate_mean``, ``gate_kept_fraction``, ``gate_std``, ``gate_surprisal_corr``,
    ``delight_mean``, ``surprisal_mean`` (see :func:`~torchrl_delight.gate.gate_diagnostics`),
    ``entropy`` (of the softmax over Q-values) and ``td_error_abs_mean``.

    One update, as :meth:`forward` runs it: ``Q(s, .)`` (:meth:`action_values`), then
    without gradients ``Q(s', .)`` of the target and the online network
    (:meth:`next_action_values`), the bootstrap value ``Q_target(s', a')`` (``a'`` the
    online network's greedy action with double DQN, the target's otherwise), the target
    ``y`` (:meth:`td_target`: the value estimator's ``value_estimate`` given that value),
    surprisal, delight and the gate (:mod:`torchrl_delight.gate`), and the weighted
    reduction. A subclass may compute those three steps its own way (e.g. for networks it
    knows), with the same results.

    Examples:
        >>> import torch
        >>> from torch import nn
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Categorical
        >>> from torchrl.modules import QValueActor
        >>> from torchrl_delight import DelightDQNLoss
        >>> n_obs, n_act, batch = 4, 3, 8
        >>> qnet = QValueActor(nn.Linear(n_obs, n_act), in_keys=["observation"], spec=Categorical(n_act))
        >>> loss = DelightDQNLoss(qnet, eta=1.0, double_dqn=True, delay_value=True)
        >>> loss.make_value_estimator(gamma=0.99)
        >>> data = TensorDict({
        ...     "observation": torch.randn(batch, n_obs),
        ...     "action": torch.randint(n_act, (batch,)),
        ...     "next": {
        ...         "observation": torch.randn(batch, n_obs),
        ...         "reward": torch.randn(batch, 1),
        ...         "done": torch.zeros(batch, 1, dtype=torch.bool),
        ...         "terminated": torch.zeros(batch, 1, dtype=torch.bool),
        ...     },
        ... }, [batch])
        >>> out = loss(data)
        >>> out["loss"].backward()
        >>> bool(0 < out["gate_mean"] < 1)
        True
    """

    @dataclass
    class _AcceptedKeys(DQNLoss._AcceptedKeys):
        """The tensordict keys this loss reads and writes; set them with :meth:`set_keys`.

        Same keys as :class:`~torchrl.objectives.DQNLoss`.
        """

    default_keys = _AcceptedKeys
    loss_keys = ("loss",)
    diagnostic_keys = (*DIAGNOSTIC_KEYS, "td_error_abs_mean")

    def __init__(
        self,
        value_network,
        *,
        eta: float = 1.0,
        gate: str = "sigmoid",
        threshold: float = 0.0,
        diagnostics: bool = True,
        group_dims: int = 0,
        temperature: str = "absolute",
        temperature_floor: float = 1e-6,
        **kwargs,
    ) -> None:
        check_gate_arguments(
            eta=eta, gate=gate, threshold=threshold, temperature=temperature, temperature_floor=temperature_floor
        )
        super().__init__(value_network, **kwargs)
        self._init_gate(eta, gate, threshold, diagnostics, group_dims, temperature, temperature_floor)
        if self.action_space not in ("categorical", "one_hot"):
            raise ValueError(
                f"action_space must be categorical or one-hot for DelightDQNLoss, got {self.action_space!r}"
            )

    @dispatch
    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        """Gated DQN loss on a batch of transitions; writes ``delta^2`` at the priority key."""
        action_values = self.action_values(tensordict)
        pick = _action_picker(tensordict.get(self.tensor_keys.action), self.action_space, action_values)
        chosen = pick(action_values)
        # Everything but Q(s, a) is a target or a weight: one no-grad block computes them all.
        with torch.no_grad():
            next_target, next_online = self.next_action_values(tensordict)
            if self.double_dqn:
                next_value = next_target.gather(-1, next_online.argmax(-1, keepdim=True))
            else:
                next_value = next_target.max(-1, keepdim=True).values
            target = self.td_target(tensordict, next_value).squeeze(-1)
            td_error = chosen.detach() - target
            squared = td_error.square()
            tensordict.set(self.tensor_keys.priority, squared.unsqueeze(-1))
            log_softmax = torch.log_softmax(action_values, dim=-1)
            ell = surprisal(pick(log_softmax))
            td_error_abs = td_error.abs()
            chi = delight(td_error_abs, ell)
            diagnose = self._computes_diagnostics
            mask = self._valid_mask(tensordict, like=chi) if diagnose or self.temperature == "relative" else None
            weight = self.gate_weight(chi, mask)
            out = {}
            if diagnose:
                entropy = -(log_softmax.exp() * log_softmax).sum(-1)
                out = gate_diagnostics(
                    weight, chi, ell, mask, self.group_dims, entropy=entropy, td_error_abs_mean=td_error_abs
                )
        per_sample = distance_loss(chosen, target, self.loss_function)

        importance = None
        if self.use_prioritized_weights in (True, "auto"):
            importance = tensordict.get(self.tensor_keys.priority_weight, None)
        out = {"loss": self._reduced(weight * per_sample, tensordict, importance), **out}
        return TensorDict(self._selected(out), batch_size=[])

    def action_values(self, tensordict: TensorDictBase) -> torch.Tensor:
        """``Q(s, .)`` with its graph: the Q-network with the loss's parameters, through its TensorDict interface."""
        states = tensordict.select(*self.value_network.in_keys, strict=False)
        with self.value_network_params.to_module(self.value_network, preserve_module_state=False):
            return self.value_network(states).get(self.tensor_keys.action_value)

    def next_action_values(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``(Q_target(s', .), Q(s', .))``, called under no-grad: the target network's action values
        (the online network's without ``delay_value``) and the online network's (None where
        neither double DQN nor the missing target needs them)."""
        following = tensordict.get("next").select(*self.value_network.in_keys, strict=False)
        action_value_key = self.tensor_keys.action_value
        next_online = None
        if self.double_dqn or not self.delay_value:
            with self.value_network_params.data.to_module(self.value_network, preserve_module_state=False):
                next_online = self.value_network(following.copy()).get(action_value_key)
        if not self.delay_value:
            return next_online, next_online
        with self.target_value_network_params.to_module(self.value_network, preserve_module_state=False):
            next_target = self.value_network(following).get(action_value_key)
        return next_target, next_online

    def td_target(self, tensordict: TensorDictBase, next_value: torch.Tensor) -> torch.Tensor:
        """The target ``y`` given the bootstrap value of ``s'`` (``[..., 1]``): the value estimator's
        ``value_estimate`` (with TD(0), ``r + gamma (1 - terminated) next_value``)."""
        return self.value_estimator.value_estimate(
            tensordict, target_params=self.target_value_network_params, next_value=next_value
        )

    def _reduced(self, value: torch.Tensor, tensordict: TensorDictBase, weights: torch.Tensor | None) -> torch.Tensor:
        """The weighted loss reduced as ``DQNLoss`` does, or per group with ``group_dims``."""
        if not self.group_dims or self.reduction == "none":
            return self._reduce_loss(value, tensordict=tensordict, weights=weights)
        mask = self._valid_mask(tensordict, like=value)
        return group_reduce(value, mask, self.group_dims, self.reduction, weights)


def _action_picker(action: torch.Tensor, action_space: str, values_like: torch.Tensor):
    """A function returning ``values[..., a]``, for categorical (index) or one-hot actions."""
    if action_space == "categorical":
        index = action if action.ndim == values_like.ndim else action.unsqueeze(-1)
        return lambda values: values.gather(-1, index).squeeze(-1)
    one_hot = action.to(values_like.dtype)
    return lambda values: (values * one_hot).sum(-1)

"""The study's networks (Linear-ReLU-Linear) wrapped as TorchRL modules.

Every network is a :class:`StackedMLP`: one network per member of a population, as
stacked weights, so one call evaluates every member (a solo run is a population of one).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import Bounded as BoundedSpec
from torchrl.data import Categorical as CategoricalSpec
from torchrl.modules import ProbabilisticActor, QValueActor, TanhNormal, ValueOperator


# A member's critic is initialised from its seed plus this, so actor and critic differ.
CRITIC_SEED_OFFSET = 7_919


class StackedMLP(nn.Module):
    """``len(seeds)`` independent Linear-ReLU-Linear networks, evaluated together.

    Weights are ``[K, n_out, n_in]`` tensors (each member's as ``nn.Linear`` lays out
    its weight) and a forward is two :func:`stacked_linear` calls (``torch.baddbmm`` on
    their transposed views), so member ``k``'s output and gradients are computed from its
    own weights and rows only, bitwise the same among K members as alone, and whatever
    zero rows pad its batch. Member ``k`` is initialised from its own seed,
    as ``nn.Linear`` initialises (uniform in ``+-1/sqrt(fan_in)``), so its start does
    not depend on its neighbours.

    Inputs are ``[K, N, n_in]`` (``N`` samples per member); ``[K, n_in]`` (one each)
    and, for a single member, ``[n_in]`` are accepted too and give outputs shaped alike.
    """

    def __init__(self, n_in: int, hidden: int, n_out: int, seeds: list[int]):
        super().__init__()
        shapes = [(n_in, hidden), (hidden, n_out)]
        generators = [torch.Generator().manual_seed(int(seed)) for seed in seeds]
        layers = [[], []]
        for generator in generators:  # each member's two layers from its own stream, in order
            for layer, (fan_in, fan_out) in zip(layers, shapes):
                layer.append(self._layer(fan_in, fan_out, generator))
        # Stored [K, out, in]: a batch times a transposed weight is about half the time of the
        # [K, in, out] layout's product on a many-row batch, for a few-output layer above all
        # (`python benchmarks/dqn_update.py`, docs/performance.md).
        self.weight1 = nn.Parameter(torch.stack([w.t() for w, _ in layers[0]]).contiguous())
        self.bias1 = nn.Parameter(torch.stack([b for _, b in layers[0]]))
        self.weight2 = nn.Parameter(torch.stack([w.t() for w, _ in layers[1]]).contiguous())
        self.bias2 = nn.Parameter(torch.stack([b for _, b in layers[1]]))

    @staticmethod
    def _layer(fan_in: int, fan_out: int, generator: torch.Generator):
        bound = 1 / math.sqrt(fan_in)
        weight = torch.empty(fan_in, fan_out).uniform_(-bound, bound, generator=generator)
        bias = torch.empty(1, fan_out).uniform_(-bound, bound, generator=generator)
        return weight, bias

    # The weights in the order :meth:`forward_with` takes them (the names of the parameters).
    weight_names = ("weight1", "bias1", "weight2", "bias2")

    @property
    def members(self) -> int:
        return self.weight1.shape[0]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_with(x, (self.weight1, self.bias1, self.weight2, self.bias2))

    @staticmethod
    def forward_with(x: torch.Tensor, weights) -> torch.Tensor:
        """:meth:`forward` with other weights, ``(weight1, bias1, weight2, bias2)`` shaped as this
        module's (:attr:`weight_names`): e.g. a target network's, held as a loss's tensors."""
        weight1, bias1, weight2, bias2 = weights
        shape = x.shape
        if x.ndim < 3:
            x = x.reshape(weight1.shape[0], 1, shape[-1])
        hidden = stacked_linear(x, weight1, bias1).relu_()
        out = stacked_linear(hidden, weight2, bias2)
        return out.reshape(*shape[:-1], out.shape[-1]) if len(shape) < 3 else out

    def acting_forward(self):
        """A NumPy ``[K, N, n_in] -> [K, N, n_out]`` function for acting (float32 arrays in and out).

        The network of :meth:`forward`, evaluated by NumPy on views of the weights, which
        optimizer steps and checkpoint loads update in place. The collectors call it once
        per env step with one state per member: on arrays that small a NumPy call costs a
        fraction of a torch call (and of ``nn.Module``'s call machinery), and the
        collectors' environments and samplers work on NumPy arrays anyway.
        """
        weight1, weight2 = (p.detach().numpy().transpose(0, 2, 1) for p in (self.weight1, self.weight2))
        bias1, bias2 = self.bias1.detach().numpy(), self.bias2.detach().numpy()

        def act(x: np.ndarray) -> np.ndarray:
            hidden = np.matmul(x, weight1)
            hidden += bias1
            np.maximum(hidden, 0.0, out=hidden)
            out = np.matmul(hidden, weight2)
            out += bias2
            return out

        # The same weights in this module's layout, for a compiled consumer (collectors/compiled.py).
        act.numpy_weights = tuple(p.detach().numpy() for p in (self.weight1, self.bias1, self.weight2, self.bias2))
        return act


# Sums over a batch's rows (the weights' gradients) are taken in blocks of this many rows.
ROW_BLOCK = 64


def stacked_linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """Each member's ``x_k @ weight_k.T + bias_k`` (``[K, N, in]``, ``[K, out, in]``, ``[K, 1, out]``),
    member k's numbers the same whatever its neighbours and however many zero rows pad its batch.

    CPU kernels would otherwise round a member's numbers by the company it keeps: a
    one-output product of a single member takes a matrix-vector kernel (so one-output
    layers get a zero second output, sliced off), and the weight gradient, a sum over the
    batch's rows, is blocked by the kernel according to the whole batch's length (so on
    batches longer than :data:`ROW_BLOCK` rows it is summed in blocks of that many, each
    block's sum autograd's own for a batch of one block, zero blocks adding nothing).
    A layer with fewer outputs than inputs (the study's last layers) takes its weight
    gradient as ``grad^T x`` rather than autograd's ``(x^T grad)^T``: the same sums, of
    which the CPU's matrix kernel computes a product with a few-column result at a fraction
    of its speed (:func:`weight_gradient`).
    """
    if weight.shape[1] == 1:
        weight = torch.cat([weight, torch.zeros_like(weight)], 1)
        bias = torch.cat([bias, torch.zeros_like(bias)], -1)
        return stacked_linear(x, weight, bias)[..., :1]
    if torch.is_grad_enabled() and weight.requires_grad:
        narrow = weight.shape[1] < weight.shape[2]
        if narrow or row_blocks(x.shape[1]) > 1:
            return _StackedLinear.apply(x, weight, bias)
    return torch.baddbmm(bias, x, weight.mT)


def row_blocks(rows: int) -> int:
    """How many :data:`ROW_BLOCK`-row blocks a weight gradient over ``rows`` rows is summed in (1: unblocked)."""
    return rows // ROW_BLOCK if rows > ROW_BLOCK and rows % ROW_BLOCK == 0 else 1


def weight_gradient(x: torch.Tensor, grad: torch.Tensor) -> torch.Tensor:
    """``grad_k^T x_k`` for each of a batch of ``[rows, in]`` inputs and ``[rows, out]`` output gradients,
    ``[batch, out, in]``: the product taken so that its result has the longer rows.

    The matrix kernel is several times slower on a product whose result has a few columns
    (a 128-row, 2-column weight gradient from 64 samples: about 5x here, ``python
    benchmarks/dqn_update.py``); for two outputs both orders give the same numbers.
    """
    if grad.shape[-1] < x.shape[-1]:
        return grad.mT.bmm(x)
    return x.mT.bmm(grad).mT


class _StackedLinear(torch.autograd.Function):
    """``baddbmm(bias, x, weight.mT)`` whose weight gradient sums the rows in blocks (:func:`stacked_linear`)
    in the faster order (:func:`weight_gradient`); every other gradient as autograd's ``baddbmm`` computes it."""

    @staticmethod
    def forward(ctx, x, weight, bias):
        ctx.save_for_backward(x, weight)
        return torch.baddbmm(bias, x, weight.mT)

    @staticmethod
    def backward(ctx, grad):
        x, weight = ctx.saved_tensors
        members, rows = x.shape[:2]
        grad_x = grad.bmm(weight) if ctx.needs_input_grad[0] else None
        blocks = row_blocks(rows)
        # Each block's sum, as autograd's baddbmm computes its whole batch's.
        partial = weight_gradient(x.reshape(members * blocks, rows // blocks, -1),
                                  grad.reshape(members * blocks, rows // blocks, -1))
        grad_weight = partial if blocks == 1 else partial.reshape(members, blocks, *partial.shape[1:]).sum(1)
        grad_bias = grad.sum(1, keepdim=True) if ctx.needs_input_grad[2] else None
        return grad_x, grad_weight, grad_bias


def make_actor(n_obs: int, n_actions: int, hidden: int, seeds: list[int]) -> ProbabilisticActor:
    """A softmax policy over ``n_actions`` for each seed's member; actions are integer indices (``"action"``)."""
    logits = TensorDictModule(StackedMLP(n_obs, hidden, n_actions, seeds), in_keys=["observation"], out_keys=["logits"])
    return ProbabilisticActor(
        logits,
        in_keys=["logits"],
        out_keys=["action"],
        distribution_class=torch.distributions.Categorical,
        spec=CategoricalSpec(n_actions),
        return_log_prob=True,
    )


# The Gaussian's mean before the tanh is kept within +-LOC_BOUND (TorchRL's ``TanhNormal``
# ``tanh_loc``/``upscale`` map, 5 by default). Unbounded, HalfCheetah's PPO means reached
# +-30: float32's tanh rounds to +-1 from about 8.7 on, so a stored action no longer tells
# which sample it was, its log-probability is read far in the tail, and PPO's ratio
# overflowed (2 of 5 seeds went to NaN). Within +-5 a sample saturates only 3.7 scales out.
LOC_BOUND = 5.0


def bounded_loc(loc: torch.Tensor) -> torch.Tensor:
    """``LOC_BOUND * tanh(loc / LOC_BOUND)``: the mean the tanh-Gaussian's base Normal is centred on."""
    return (loc / LOC_BOUND).tanh() * LOC_BOUND


class MemberScale(nn.Module):
    """``loc -> (bounded_loc(loc), scale)`` with a state-independent scale per member and action dimension.

    TorchRL's PPO MuJoCo example (``sota-implementations/ppo``) pairs a ``TanhNormal``
    with ``tensordict.nn.AddStateIndependentNormalScale``; this is that, one learned
    ``log_scale`` of shape ``[K, 1, action_size]`` per population (``scale =
    exp(log_scale)``, initially ``exp(init)``), for ``loc`` of shape ``[K, N, d]``,
    ``[K, d]`` or (one member) ``[d]``, with the mean bounded (:func:`bounded_loc`).
    """

    def __init__(self, members: int, action_size: int, init: float = 0.0):
        super().__init__()
        self.log_scale = nn.Parameter(torch.full((members, 1, action_size), float(init)))

    def forward(self, loc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        log_scale = self.log_scale if loc.ndim == 3 else self.log_scale.reshape(loc.shape[:-1] + (-1,))
        return bounded_loc(loc), log_scale.exp().expand_as(loc)


def make_gaussian_actor(
    n_obs: int, low: list[float], high: list[float], hidden: int, seeds: list[int]
) -> ProbabilisticActor:
    """A tanh-squashed Gaussian policy onto ``[low, high]`` for each seed's member (actions ``"action"``, floats).

    The mean comes from the study's network (:class:`StackedMLP`), the scale is
    state-independent and the mean bounded (:class:`MemberScale`); ``TanhNormal`` maps the Gaussian into the
    task's bounds, so every action the environment sees is one the loss can score. Its
    density can exceed 1 (``-log pi < 0``), which is what ``surprisal_clip`` is for.
    """
    action_size = len(low)
    mean = TensorDictModule(StackedMLP(n_obs, hidden, action_size, seeds), in_keys=["observation"], out_keys=["loc"])
    scale = TensorDictModule(MemberScale(len(seeds), action_size), in_keys=["loc"], out_keys=["loc", "scale"])
    low_t, high_t = torch.tensor(low, dtype=torch.float32), torch.tensor(high, dtype=torch.float32)
    return ProbabilisticActor(
        TensorDictSequential(mean, scale),
        in_keys=["loc", "scale"],
        out_keys=["action"],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": low_t, "high": high_t},
        spec=BoundedSpec(low_t, high_t, shape=(action_size,)),
        return_log_prob=True,
    )


def make_policy(task: dict, hidden: int, seeds: list[int]) -> ProbabilisticActor:
    """The task's policy: a softmax over its discrete actions, or a tanh-Gaussian onto its bounds."""
    if task["n_actions"] is not None:
        return make_actor(task["observation_size"], task["n_actions"], hidden, seeds)
    return make_gaussian_actor(task["observation_size"], task["action_low"], task["action_high"], hidden, seeds)


def acting_policy(actor: ProbabilisticActor):
    """A ``[K, N, obs]`` NumPy-array function for the fast collectors: logits (a NumPy array),
    or ``(loc, scale)`` of a Gaussian actor (no-grad tensors)."""
    forward = logits_module(actor).acting_forward()
    inner = actor.module[0]
    if not isinstance(inner, TensorDictSequential):
        return forward
    log_scale = inner.module[1].module.log_scale.detach()  # a view: optimizer steps update it in place

    def act(x: np.ndarray):
        return bounded_loc(torch.from_numpy(forward(x))), log_scale.exp()

    return act


def distribution_inputs(actor: ProbabilisticActor, observation: torch.Tensor) -> dict[str, torch.Tensor]:
    """What the actor's network writes for its distribution, from ``observation``, by calling the
    study's modules themselves: ``{"logits": ...}`` for :func:`make_actor`'s actor,
    ``{"loc": ..., "scale": ...}`` for :func:`make_gaussian_actor`'s (the keys its distribution reads)."""
    inner = actor.module[0]
    if not isinstance(inner, TensorDictSequential):
        return {inner.out_keys[0]: inner.module(observation)}
    mean, scale = inner.module
    loc, spread = scale.module(mean.module(observation))
    return dict(zip(scale.out_keys, (loc, spread)))


def make_critic(n_obs: int, hidden: int, seeds: list[int]) -> ValueOperator:
    """A state-value network for each seed's member (seeded apart from the actor's)."""
    return ValueOperator(StackedMLP(n_obs, hidden, 1, [seed + CRITIC_SEED_OFFSET for seed in seeds]), in_keys=["observation"])


def make_q_network(n_obs: int, n_actions: int, hidden: int, seeds: list[int] = (0,)) -> QValueActor:
    """An action-value network for each seed's member; actions are integer indices (``"action"``)."""
    return QValueActor(
        StackedMLP(n_obs, hidden, n_actions, list(seeds)), in_keys=["observation"], spec=CategoricalSpec(n_actions)
    )


def logits_module(actor: ProbabilisticActor) -> StackedMLP:
    """The networks mapping observations to logits inside :func:`make_actor`'s actor
    (to the Gaussian's mean inside :func:`make_gaussian_actor`'s)."""
    inner = actor.module[0]
    return inner.module[0].module if isinstance(inner, TensorDictSequential) else inner.module


def q_module(q_network: QValueActor) -> nn.Module:
    """The plain ``nn.Module`` mapping observations to Q-values inside :func:`make_q_network`'s actor."""
    return q_network.module[0].module

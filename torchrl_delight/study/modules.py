"""The study's networks (Linear-ReLU-Linear) wrapped as TorchRL modules."""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Categorical as CategoricalSpec
from torchrl.modules import ProbabilisticActor, QValueActor, ValueOperator


def mlp(n_in: int, hidden: int, n_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Linear(hidden, n_out))


def make_actor(n_obs: int, n_actions: int, hidden: int) -> ProbabilisticActor:
    """A softmax policy over ``n_actions``; actions are integer indices (``"action"``)."""
    logits = TensorDictModule(mlp(n_obs, hidden, n_actions), in_keys=["observation"], out_keys=["logits"])
    return ProbabilisticActor(
        logits,
        in_keys=["logits"],
        out_keys=["action"],
        distribution_class=torch.distributions.Categorical,
        spec=CategoricalSpec(n_actions),
        return_log_prob=True,
    )


def make_critic(n_obs: int, hidden: int) -> ValueOperator:
    return ValueOperator(mlp(n_obs, hidden, 1), in_keys=["observation"])


def make_q_network(n_obs: int, n_actions: int, hidden: int) -> QValueActor:
    return QValueActor(mlp(n_obs, hidden, n_actions), in_keys=["observation"], spec=CategoricalSpec(n_actions))


def logits_module(actor: ProbabilisticActor) -> nn.Module:
    """The plain ``nn.Module`` mapping observations to logits inside :func:`make_actor`'s actor."""
    return actor.module[0].module


def q_module(q_network: QValueActor) -> nn.Module:
    """The plain ``nn.Module`` mapping observations to Q-values inside :func:`make_q_network`'s actor."""
    return q_network.module[0].module

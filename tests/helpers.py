"""Small networks and batches shared by the loss tests."""

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Categorical as CategoricalSpec
from torchrl.modules import OneHotCategorical, ProbabilisticActor, QValueActor, ValueOperator

N_OBS, N_ACT = 4, 3


def discrete_actor(n_obs=N_OBS, n_act=N_ACT):
    net = nn.Sequential(nn.Linear(n_obs, 16), nn.ReLU(), nn.Linear(16, n_act))
    return ProbabilisticActor(
        TensorDictModule(net, in_keys=["observation"], out_keys=["logits"]),
        in_keys=["logits"],
        distribution_class=OneHotCategorical,
        return_log_prob=True,
    )


def critic(n_obs=N_OBS):
    return ValueOperator(nn.Sequential(nn.Linear(n_obs, 16), nn.Tanh(), nn.Linear(16, 1)), in_keys=["observation"])


def q_actor(n_obs=N_OBS, n_act=N_ACT):
    net = nn.Sequential(nn.Linear(n_obs, 16), nn.ReLU(), nn.Linear(16, n_act))
    return QValueActor(net, in_keys=["observation"], spec=CategoricalSpec(n_act))


def transitions(batch=16, n_obs=N_OBS, n_act=N_ACT, one_hot=True, terminal_every=5):
    action = torch.randint(n_act, (batch,))
    done = torch.zeros(batch, 1, dtype=torch.bool)
    done[terminal_every - 1 :: terminal_every] = True
    return TensorDict(
        {
            "observation": torch.randn(batch, n_obs),
            "action": nn.functional.one_hot(action, n_act) if one_hot else action,
            "next": {
                "observation": torch.randn(batch, n_obs),
                "reward": torch.randn(batch, 1),
                "done": done.clone(),
                "terminated": done.clone(),
            },
        },
        [batch],
    )


def with_advantage(batch_td, scale=1.0):
    batch_td["advantage"] = scale * torch.randn(batch_td.shape[0], 1)
    batch_td["value_target"] = torch.randn(batch_td.shape[0], 1)
    return batch_td


def params_of(module):
    return [p.detach().clone() for p in module.parameters()]

"""PPO (TorchRL's ClipPPOLoss with GAE), the continuous-control reference arm, for a
population of runs trained side by side; a solo run is a population of one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig

from torchrl_delight.study.collectors import TanhNormalActions
from torchrl_delight.study.collectors.rollouts import RolloutCollector
from torchrl_delight.study.config import budget
from torchrl_delight.study.envs import describe
from torchrl_delight.study.modules import acting_policy, make_critic, make_policy
from torchrl_delight.study.trainers.harness import Harness
from torchrl_delight.study.trainers.losses import make_ppo_loss
from torchrl_delight.study.trainers.optim import clear_grads, clip_member_grad_norms

# The loss's outputs PPO minimises (summed) and logs: the clipped surrogate's and the critic's.
PPO_TERMS = ("loss_objective", "loss_critic")
# A member's minibatch order comes from its own stream: seed + this.
MINIBATCH_SEED_OFFSET = 104_729


class MinibatchOrder:
    """Each member's own shuffle of a rollout's steps, epoch after epoch (checkpointed)."""

    def __init__(self, seeds: list[int]):
        self._rngs = [np.random.default_rng(seed + MINIBATCH_SEED_OFFSET) for seed in seeds]

    def permutations(self, steps: int) -> torch.Tensor:
        return torch.from_numpy(np.stack([rng.permutation(steps) for rng in self._rngs]))

    def member_state(self, k: int) -> dict:
        return self._rngs[k].bit_generator.state

    def load_member_state(self, k: int, state: dict) -> None:
        self._rngs[k].bit_generator.state = state


def make_collector(cfgs: list[DictConfig], actor, task: dict) -> RolloutCollector:
    """Fixed-length rollouts of ``method.rollout_steps`` steps, for every member at once."""
    first = cfgs[0]
    actions = TanhNormalActions(task["action_low"], task["action_high"]) if task["n_actions"] is None else None
    seeds = [cfg.seed for cfg in cfgs]
    return RolloutCollector(first.env.id, acting_policy(actor), seeds, int(first.method.rollout_steps), actions)


def update(loss, optimizer, batch, order: MinibatchOrder, method: DictConfig, active: list[bool],
           terms=PPO_TERMS, logged=()) -> list[dict]:
    """``method.epochs`` passes over each member's rollout in minibatches; each member's mean losses.

    Minimises the sum of the loss's output ``terms`` (each member's minibatch mean of
    each); those and the ``logged`` outputs are each member's means over the update.
    """
    params = [p for group in optimizer.param_groups for p in group["params"]]
    members, steps = batch.shape[0], batch.shape[1]
    size = int(method.minibatch_size)
    keys = [*terms, *logged]
    sums = torch.zeros(len(keys), members)
    count = 0
    with torch.no_grad():  # the behaviour policy's log-probabilities, which the ratio divides by
        behaviour = loss.actor_network.get_dist(batch.clone(False)).log_prob(batch.get(loss.tensor_keys.action))
        batch.set(loss.tensor_keys.sample_log_prob, behaviour)
    for _ in range(int(method.epochs)):
        with torch.no_grad():
            loss.value_estimator(batch)  # GAE on the whole rollout, each epoch (as TorchRL's example)
        order_k = order.permutations(steps)
        for start in range(0, steps - size + 1, size):
            minibatch = _gather(batch, order_k[:, start : start + size])
            out = loss(minibatch)
            means = [out[key].reshape(members, -1).mean(1) for key in keys]  # [K] each
            clear_grads(optimizer)
            total(means[: len(terms)]).backward()
            clip_member_grad_norms(params, float(method.max_grad_norm))
            optimizer.step(active)
            sums += torch.stack([mean.detach() for mean in means])
            count += 1
    columns = (sums / max(count, 1)).tolist()
    return [{key: column[k] for key, column in zip(keys, columns)} for k in range(members)]


def total(terms: list[torch.Tensor]) -> torch.Tensor:
    """The sum over members of every term (what one backward pass differentiates)."""
    loss = terms[0].sum()
    for term in terms[1:]:
        loss = loss + term.sum()
    return loss


def _gather(batch, index: torch.Tensor):
    """Rows ``index[k]`` of member k's steps, for every member: a ``[K, M]`` batch."""
    members = torch.arange(batch.shape[0]).unsqueeze(1)
    return batch[members, index]


def train_ppo(cfgs: list[DictConfig], run_dirs: list[Path], tensorboards=None,
              make_loss=make_ppo_loss, terms=PPO_TERMS, logged=()) -> list[dict]:
    """PPO's loop; an arm that differs from PPO in its loss alone passes its own ``make_loss(cfgs, actor, critic)``,
    the output keys it minimises (``terms``: its actor term's and the critic's) and any others it logs."""
    harness = Harness(cfgs, run_dirs, tensorboards)  # threads and seeds first
    first, method, seeds = cfgs[0], cfgs[0].method, harness.seeds
    task = describe(first.env.id)
    actor = make_policy(task, first.env.hidden, seeds)
    critic = make_critic(task["observation_size"], first.env.hidden, seeds)
    loss = make_loss(cfgs, actor, critic)
    optimizer = harness.adam((actor.parameters(), method.lr), (critic.parameters(), method.lr))
    collector = make_collector(cfgs, actor, task)
    order = MinibatchOrder(seeds)
    params = [*actor.parameters(), *critic.parameters()]
    books = harness.open([*terms, *logged], params, optimizer, collector=collector, order=order)
    step_budget = budget(first)[1]

    def active(k: int) -> bool:
        over_steps = step_budget is not None and collector.steps_taken[k] >= step_budget
        return not (books[k].done or over_steps)

    for flags in harness.iterations(active):  # one rollout of every member, trained on by those still active
        if method.anneal_lr and step_budget is not None:  # linear to 0 over the step budget, as TorchRL's example
            optimizer.lr_scale = 1.0 - min(collector.steps_taken) / step_budget
        batch, finished = collector.collect()
        diagnostics = update(loss, optimizer, batch, order, method, flags, terms, logged)
        harness.log(finished, diagnostics, flags)
    return harness.finish(collector)


__all__ = ["train_ppo"]

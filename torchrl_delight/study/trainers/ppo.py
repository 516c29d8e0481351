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
from torchrl_delight.study.trainers.losses import make_ppo_loss
from torchrl_delight.study.trainers.members import MemberState
from torchrl_delight.study.trainers.optim import MemberAdam, clear_grads, clip_member_grad_norms
from torchrl_delight.study.trainers.runbook import RunBook, columns_for
from torchrl_delight.study.trainers.runtime import fewer_gc_pauses, seed_everything

COLUMNS = ["loss_objective", "loss_critic"]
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


def update(loss, optimizer, batch, order: MinibatchOrder, method: DictConfig, active: list[bool]) -> list[dict]:
    """``method.epochs`` passes over each member's rollout in minibatches; each member's mean losses."""
    params = [p for group in optimizer.param_groups for p in group["params"]]
    steps = batch.shape[1]
    size = int(method.minibatch_size)
    sums = torch.zeros(2, batch.shape[0])
    count = 0
    with torch.no_grad():  # the behaviour policy's log-probabilities, which the ratio divides by
        behaviour = loss.actor_network.get_dist(batch.clone(False)).log_prob(batch.get(loss.tensor_keys.action))
        batch.set(loss.tensor_keys.sample_log_prob, behaviour)
    for _ in range(int(method.epochs)):
        with torch.no_grad():
            loss.value_estimator(batch)  # GAE on the whole rollout, each epoch (as TorchRL's example)
        order_k = order.permutations(steps)
        for start in range(0, steps - size + 1, size):
            index = order_k[:, start : start + size]
            minibatch = _gather(batch, index)
            out = loss(minibatch)
            objective = out["loss_objective"].reshape(batch.shape[0], -1).mean(1)
            critic = out["loss_critic"].reshape(batch.shape[0], -1).mean(1)
            clear_grads(optimizer)
            (objective.sum() + critic.sum()).backward()
            clip_member_grad_norms(params, float(method.max_grad_norm))
            optimizer.step(active)
            sums += torch.stack([objective.detach(), critic.detach()])
            count += 1
    means = (sums / max(count, 1)).tolist()
    return [{"loss_objective": means[0][k], "loss_critic": means[1][k]} for k in range(batch.shape[0])]


def _gather(batch, index: torch.Tensor):
    """Rows ``index[k]`` of member k's steps, for every member: a ``[K, M]`` batch."""
    members = torch.arange(batch.shape[0]).unsqueeze(1)
    return batch[members, index]


def train_ppo(cfgs: list[DictConfig], run_dirs: list[Path], tensorboards=None) -> list[dict]:
    first, method = cfgs[0], cfgs[0].method
    seed_everything(first.seed, first.threads)
    task = describe(first.env.id)
    seeds = [cfg.seed for cfg in cfgs]
    actor = make_policy(task, first.env.hidden, seeds)
    critic = make_critic(task["observation_size"], first.env.hidden, seeds)
    loss = make_ppo_loss(cfgs, actor, critic)
    optimizer = MemberAdam([(actor.parameters(), method.lr), (critic.parameters(), method.lr)], len(cfgs), fused=first.optim.fused)
    actions = TanhNormalActions(task["action_low"], task["action_high"]) if task["n_actions"] is None else None
    collector = RolloutCollector(first.env.id, acting_policy(actor), seeds, int(method.rollout_steps), actions)
    order = MinibatchOrder(seeds)
    params = [*actor.parameters(), *critic.parameters()]
    books = [
        RunBook(cfg, run_dir, columns_for(COLUMNS), {"member": MemberState(k, params, optimizer, collector=collector, order=order)})
        for k, (cfg, run_dir) in enumerate(zip(cfgs, run_dirs))
    ]
    for k, book in enumerate(books):
        book.open(tensorboards[k] if tensorboards else None, progress=k == 0)
    step_budget = budget(first)[1]

    def active(k: int) -> bool:
        over_steps = step_budget is not None and collector.steps_taken[k] >= step_budget
        return not (books[k].done or over_steps)

    with fewer_gc_pauses():
        while any(active(k) for k in range(len(books))):
            flags = [active(k) for k in range(len(books))]
            if method.anneal_lr and step_budget is not None:  # linear to 0 over the step budget, as TorchRL's example
                optimizer.lr_scale = 1.0 - min(collector.steps_taken) / step_budget
            batch, finished = collector.collect()
            diagnostics = update(loss, optimizer, batch, order, method, flags)
            for k, book in enumerate(books):
                if not flags[k]:
                    continue
                previous = book.episode
                for episode in finished[k]:
                    book.log_episode(episode, diagnostics[k])
                book.save_if_due(previous)
    collector.close()
    return [book.finish() for book in books]


__all__ = ["train_ppo"]

"""Actor-critic REINFORCE with or without the delight gate (the study's DPG and its vanilla twin),
for a population of runs trained side by side; a solo run is a population of one."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from torchrl_delight.study.collectors import FastEpisodeCollector, TanhNormalActions, TorchRLEpisodeCollector
from torchrl_delight.study.envs import describe
from torchrl_delight.study.modules import acting_policy, make_critic, make_policy
from torchrl_delight.study.trainers.harness import Harness
from torchrl_delight.study.trainers.losses import make_pg_loss
from torchrl_delight.study.trainers.optim import clear_grads

# Beside the base columns: the losses, and how often a continuous policy's surprisal was negative or clipped.
COLUMNS = ["loss_actor", "loss_value", "surprisal_negative_fraction", "surprisal_clipped_fraction"]


def make_collector(cfgs: list[DictConfig], actor, task: dict):
    first = cfgs[0]
    if first.collector == "torchrl":
        (cfg,) = cfgs  # solo runs only (checked with the config)
        return TorchRLEpisodeCollector(cfg.env.id, actor, cfg.episodes_per_batch, cfg.env.reward_shaping, cfg.seed)
    seeds = [cfg.seed for cfg in cfgs]
    actions = TanhNormalActions(task["action_low"], task["action_high"]) if task["n_actions"] is None else None
    return FastEpisodeCollector(
        first.env.id, acting_policy(actor), seeds, first.episodes_per_batch, first.env.reward_shaping, actions=actions
    )


def update(loss, optimizer, batch, active: list[bool]) -> list[dict]:
    """One gradient step for every active member on its own episodes; returns each member's losses and diagnostics."""
    out = loss(batch)
    clear_grads(optimizer)
    (out["loss_actor"].sum() + out["loss_value"].sum()).backward()
    optimizer.step(active)
    columns = {key: value.detach().tolist() for key, value in out.items()}
    return [{key: values[k] for key, values in columns.items()} for k in range(len(active))]


def train_pg(cfgs: list[DictConfig], run_dirs: list[Path], tensorboards=None) -> list[dict]:
    harness = Harness(cfgs, run_dirs, tensorboards)  # threads and seeds first
    first, seeds = cfgs[0], harness.seeds
    task = describe(first.env.id)
    actor = make_policy(task, first.env.hidden, seeds)
    critic = make_critic(task["observation_size"], first.env.hidden, seeds)
    loss = make_pg_loss(cfgs, actor, critic, task)
    optimizer = harness.adam((actor.parameters(), first.env.lr_policy), (critic.parameters(), first.env.lr_value))
    collector = make_collector(cfgs, actor, task)
    books = harness.open(COLUMNS, [*actor.parameters(), *critic.parameters()], optimizer, collector=collector)

    for active in harness.iterations():  # until every member's run is done
        # The last batch may be smaller, so that every episode trained on is logged.
        counts = [int(min(cfg.episodes_per_batch, book.episodes_left())) for cfg, book in zip(cfgs, books)]
        batch, stats = collector.collect(counts)
        diagnostics = update(loss, optimizer, batch, active)
        harness.log(stats, diagnostics)
    return harness.finish(collector)


__all__ = ["train_pg"]

"""Actor-critic REINFORCE with or without the delight gate (the study's DPG and its vanilla twin)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from torchrl_delight.study.collectors import FastEpisodeCollector, TorchRLEpisodeCollector, episode_stats
from torchrl_delight.study.envs import describe
from torchrl_delight.study.modules import logits_module, make_actor, make_critic
from torchrl_delight.study.trainers.losses import make_pg_loss
from torchrl_delight.study.trainers.optim import clear_grads, make_adam
from torchrl_delight.study.trainers.runbook import RunBook, columns_for
from torchrl_delight.study.trainers.runtime import fewer_gc_pauses, seed_everything

LOSS_COLUMNS = ["loss_actor", "loss_value"]


def make_collector(cfg: DictConfig, actor, n_episodes: int):
    kwargs = dict(n_envs=n_episodes, reward_shaping=cfg.env.reward_shaping, seed=cfg.seed)
    if cfg.collector == "torchrl":
        return TorchRLEpisodeCollector(cfg.env.id, actor, **kwargs)
    return FastEpisodeCollector(cfg.env.id, logits_module(actor), **kwargs)


def update(loss, optimizer, batch) -> dict:
    out = loss(batch)
    clear_grads(optimizer)
    (out["loss_actor"] + out["loss_value"]).backward()
    optimizer.step()
    return {key: float(value.detach()) for key, value in out.items()}


def train_pg(cfg: DictConfig, run_dir: Path, tensorboard=None) -> dict:
    seed_everything(cfg.seed, cfg.threads)
    task = describe(cfg.env.id)
    actor = make_actor(task["observation_size"], task["n_actions"], cfg.env.hidden)
    critic = make_critic(task["observation_size"], cfg.env.hidden)
    loss = make_pg_loss(cfg, actor, critic)
    optimizer = make_adam(
        [(actor.parameters(), cfg.env.lr_policy), (critic.parameters(), cfg.env.lr_value)], fused=cfg.optim.fused
    )
    collector = make_collector(cfg, actor, cfg.episodes_per_batch)
    book = RunBook(cfg, run_dir, columns_for(LOSS_COLUMNS), {"loss": loss, "optimizer": optimizer, "collector": collector})
    book.open(tensorboard)  # restores the parts from the checkpoint when resuming

    with fewer_gc_pauses():
        while not book.done:
            # The last batch may be smaller, so that every episode trained on is logged.
            batch = collector.collect(min(cfg.episodes_per_batch, book.total_episodes - book.episode))
            diagnostics = update(loss, optimizer, batch)
            previous = book.episode
            for stats in episode_stats(batch):
                book.log_episode(stats, diagnostics)
            book.save_if_due(previous)
    collector.close()
    return book.finish()


__all__ = ["train_pg"]

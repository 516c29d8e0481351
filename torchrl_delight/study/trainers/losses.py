"""The study's two losses built from a run's config."""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from torchrl.objectives import ValueEstimators

from torchrl_delight import DelightDQNLoss, DelightReinforceLoss


def make_pg_loss(cfgs: list[DictConfig], actor, critic) -> DelightReinforceLoss:
    """One loss for a population's members (a batch's first dimension): each its own eta and threshold.

    Members share everything else (the sweeper groups only runs that do).
    """
    method = cfgs[0].method
    loss = DelightReinforceLoss(
        actor,
        critic,
        eta=torch.tensor([float(cfg.eta) for cfg in cfgs]),
        gate=method.gate,
        threshold=torch.tensor([float(cfg.method.threshold) for cfg in cfgs]),
        surprisal_clip=method.surprisal_clip,
        normalize_advantage=method.normalize_advantage,
        loss_critic_type=method.loss_critic_type,
        group_dims=1,
    )
    # TD(1) on whole episodes: Monte-Carlo returns minus the value baseline (the study's setting).
    loss.make_value_estimator(ValueEstimators.TD1, gamma=cfgs[0].env.gamma)
    return loss


def make_dqn_loss(cfgs: list[DictConfig], q_network) -> DelightDQNLoss:
    """One loss for a population's members (a batch's first dimension): each its own eta and threshold."""
    method = cfgs[0].method
    loss = DelightDQNLoss(
        q_network,
        eta=torch.tensor([float(cfg.eta) for cfg in cfgs]),
        gate=method.gate,
        threshold=torch.tensor([float(cfg.method.threshold) for cfg in cfgs]),
        double_dqn=method.double_dqn,
        delay_value=True,
        loss_function=method.loss_function,
        action_space="categorical",
        group_dims=1,
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfgs[0].env.gamma)
    loss.loss_mask_key = None  # replay batches are single transitions: nothing is padded
    return loss

"""The study's two losses built from a run's config."""

from __future__ import annotations

from omegaconf import DictConfig
from torchrl.objectives import ValueEstimators

from torchrl_delight import DelightDQNLoss, DelightReinforceLoss


def make_pg_loss(cfg: DictConfig, actor, critic) -> DelightReinforceLoss:
    method = cfg.method
    loss = DelightReinforceLoss(
        actor,
        critic,
        eta=cfg.eta,
        gate=method.gate,
        threshold=method.threshold,
        surprisal_clip=method.surprisal_clip,
        normalize_advantage=method.normalize_advantage,
        loss_critic_type=method.loss_critic_type,
    )
    # TD(1) on whole episodes: Monte-Carlo returns minus the value baseline (the study's setting).
    loss.make_value_estimator(ValueEstimators.TD1, gamma=cfg.env.gamma)
    return loss


def make_dqn_loss(cfg: DictConfig, q_network) -> DelightDQNLoss:
    method = cfg.method
    loss = DelightDQNLoss(
        q_network,
        eta=cfg.eta,
        gate=method.gate,
        threshold=method.threshold,
        double_dqn=method.double_dqn,
        delay_value=True,
        loss_function=method.loss_function,
        action_space="categorical",
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.env.gamma)
    loss.loss_mask_key = None  # replay batches are single transitions: nothing is padded
    return loss

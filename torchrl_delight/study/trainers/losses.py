"""The study's losses built from a run's config: the two delight losses, and TorchRL's
ClipPPOLoss for the PPO reference arm."""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from torchrl_delight import DelightDQNLoss, DelightReinforceLoss
from torchrl_delight.study.config import surprisal_clip


def per_member(values: list):
    """One setting for a population: the value all members share, or the list of theirs."""
    return values[0] if all(value == values[0] for value in values) else list(values)


def make_pg_loss(cfgs: list[DictConfig], actor, critic, task: dict) -> DelightReinforceLoss:
    """One loss for a population's members (a batch's first dimension): each its own eta,
    threshold, gate kind and advantage standardisation.

    Members share everything else (the sweeper groups only runs that do). ``task`` is
    :func:`~torchrl_delight.study.envs.describe`'s (``surprisal_clip=auto`` reads it).
    """
    method = cfgs[0].method
    loss = DelightReinforceLoss(
        actor,
        critic,
        eta=torch.tensor([float(cfg.eta) for cfg in cfgs]),
        gate=per_member([cfg.method.gate for cfg in cfgs]),
        threshold=torch.tensor([float(cfg.method.threshold) for cfg in cfgs]),
        surprisal_clip=surprisal_clip(method, task),
        temperature=method.temperature,
        temperature_floor=float(method.temperature_floor),
        surprisal_pairing=method.surprisal_pairing,
        entropy_bonus=method.entropy_bonus,
        normalize_advantage=per_member([bool(cfg.method.normalize_advantage) for cfg in cfgs]),
        loss_critic_type=method.loss_critic_type,
        group_dims=1,
        # The networks' own parameters (which the optimizer steps), not swapped in per call.
        functional=False,
    )
    if method.advantage == "gae":
        loss.make_value_estimator(ValueEstimators.GAE, gamma=cfgs[0].env.gamma, lmbda=float(method.gae_lambda))
    else:  # TD(1) on whole episodes: Monte-Carlo returns minus the value baseline (the study's setting)
        loss.make_value_estimator(ValueEstimators.TD1, gamma=cfgs[0].env.gamma)
    return loss


def make_dqn_loss(cfgs: list[DictConfig], q_network) -> DelightDQNLoss:
    """One loss for a population's members (a batch's first dimension): each its own eta, threshold and gate kind."""
    method = cfgs[0].method
    loss = DelightDQNLoss(
        q_network,
        eta=torch.tensor([float(cfg.eta) for cfg in cfgs]),
        gate=per_member([cfg.method.gate for cfg in cfgs]),
        threshold=torch.tensor([float(cfg.method.threshold) for cfg in cfgs]),
        temperature=method.temperature,
        temperature_floor=float(method.temperature_floor),
        double_dqn=method.double_dqn,
        delay_value=True,
        loss_function=method.loss_function,
        action_space="categorical",
        group_dims=1,
    )
    loss.make_value_estimator(ValueEstimators.TD0, gamma=cfgs[0].env.gamma)
    loss.loss_mask_key = None  # replay batches are single transitions: nothing is padded
    return loss


def make_ppo_loss(cfgs: list[DictConfig], actor, critic) -> ClipPPOLoss:
    """TorchRL's ``ClipPPOLoss`` with its GAE, unchanged, for a population's members.

    Per-sample losses (``reduction="none"``), so that each member's loss is its own
    minibatch mean, and advantages standardised per member (dimension 0 excluded).
    """
    method = cfgs[0].method
    loss = ClipPPOLoss(
        actor,
        critic,
        clip_epsilon=float(method.clip_epsilon),
        entropy_bonus=float(method.entropy_coef) > 0,
        entropy_coeff=float(method.entropy_coef),
        critic_coeff=float(method.critic_coef),
        loss_critic_type=method.loss_critic_type,
        normalize_advantage=bool(method.normalize_advantage),
        normalize_advantage_exclude_dims=(0,),
        reduction="none",
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=cfgs[0].env.gamma, lmbda=float(method.gae_lambda))
    return loss

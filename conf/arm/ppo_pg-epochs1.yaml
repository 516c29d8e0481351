# @package _global_
# PPO-loop arm: the vanilla twin, one epoch a rollout (no stale data).
defaults:
  - override /method: ppo_pg
method:
  epochs: 1

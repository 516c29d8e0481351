# @package _global_
# PPO-loop arm: the delight gate in PPO's loop at eta = 0.01, one epoch a rollout (no stale data).
defaults:
  - override /method: ppo_dg
eta: 0.01
method:
  epochs: 1

# @package _global_
# PPO-loop arm: the delight gate in PPO's loop at eta = 0.01, at PPO's epochs.
defaults:
  - override /method: ppo_dg
eta: 0.01

# @package _global_
# PPO-loop arm: PPO itself (TorchRL's ClipPPOLoss), at its own epochs.
defaults:
  - override /method: ppo

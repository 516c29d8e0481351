# @package _global_
# PPO-loop arm: the vanilla twin (plain policy gradient in PPO's loop), at PPO's epochs.
defaults:
  - override /method: ppo_pg

# @package _global_
# Study row: cartpole with reinforce.
defaults:
  - override /env: cartpole
  - override /method: reinforce

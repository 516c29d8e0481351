# @package _global_
# Study row: acrobot with reinforce.
defaults:
  - override /env: acrobot
  - override /method: reinforce

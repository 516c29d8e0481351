# @package _global_
# Study row: lunarlander with reinforce.
defaults:
  - override /env: lunarlander
  - override /method: reinforce

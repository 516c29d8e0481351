# @package _global_
# eta sweep arm: DPG at eta = 30.
defaults:
  - override /method: dpg
eta: 30

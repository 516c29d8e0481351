# @package _global_
# eta sweep arm: DPG at eta = 0.1.
defaults:
  - override /method: dpg
eta: 0.1

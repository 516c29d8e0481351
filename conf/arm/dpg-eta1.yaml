# @package _global_
# eta sweep arm: DPG at eta = 1.
defaults:
  - override /method: dpg
eta: 1

# @package _global_
# eta sweep arm: DPG at eta = 100.
defaults:
  - override /method: dpg
eta: 100

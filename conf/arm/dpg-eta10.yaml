# @package _global_
# eta sweep arm: DPG at eta = 10.
defaults:
  - override /method: dpg
eta: 10

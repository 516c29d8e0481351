# @package _global_
# eta sweep arm: DPG at eta = 0.01.
defaults:
  - override /method: dpg
eta: 0.01

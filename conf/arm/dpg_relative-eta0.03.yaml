# @package _global_
# relative-temperature sweep arm: DPG whose temperature is 0.03 x the batch's median |chi|.
defaults:
  - override /method: dpg_relative
eta: 0.03

# @package _global_
# Study row: cartpole with dpg.
defaults:
  - override /env: cartpole
  - override /method: dpg

# @package _global_
# Study row: acrobot with dpg.
defaults:
  - override /env: acrobot
  - override /method: dpg

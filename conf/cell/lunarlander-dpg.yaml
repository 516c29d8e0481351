# @package _global_
# Study row: lunarlander with dpg.
defaults:
  - override /env: lunarlander
  - override /method: dpg

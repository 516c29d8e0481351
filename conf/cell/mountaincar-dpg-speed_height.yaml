# @package _global_
# Study row: MountainCar with dpg, reward shaping speed_height (section 4.4).
defaults:
  - override /env: mountaincar
  - override /method: dpg
env:
  reward_shaping: speed_height

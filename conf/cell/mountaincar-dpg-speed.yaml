# @package _global_
# Study row: MountainCar with dpg, reward shaping speed (section 4.4).
defaults:
  - override /env: mountaincar
  - override /method: dpg
env:
  reward_shaping: speed

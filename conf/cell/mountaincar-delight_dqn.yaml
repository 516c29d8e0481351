# @package _global_
# Study row: MountainCar with delight_dqn, shaping speed_height_goal (section 5.2).
defaults:
  - override /env: mountaincar
  - override /method: delight_dqn
env:
  reward_shaping: speed_height_goal

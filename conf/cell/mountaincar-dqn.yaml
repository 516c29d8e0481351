# @package _global_
# Study row: MountainCar with dqn, shaping speed_height_goal (section 5.2).
defaults:
  - override /env: mountaincar
  - override /method: dqn
env:
  reward_shaping: speed_height_goal

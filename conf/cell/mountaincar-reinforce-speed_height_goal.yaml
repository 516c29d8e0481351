# @package _global_
# Study row: MountainCar with reinforce, reward shaping speed_height_goal (section 4.4).
defaults:
  - override /env: mountaincar
  - override /method: reinforce
env:
  reward_shaping: speed_height_goal

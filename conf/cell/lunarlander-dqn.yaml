# @package _global_
# dqn on lunarlander: the study's DQN settings (Table 2's MountainCar column, section 5), raw
# rewards, 500 episodes (the study gives no DQN budget here; by episode 500 the
# per-episode epsilon decay, 0.995, has brought epsilon to 0.08).
defaults:
  - override /env: lunarlander
  - override /method: dqn
episodes: 500

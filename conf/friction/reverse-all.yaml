# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 10, M = 2, all four frictions together, the bug a broken actor's: a tenth of the batches all landmine (the all-zeros answer).
defaults:
  - override /env: reverse
setting: reverse-all
env:
  learner_updates: 10000
actors:
  lag: 10
  buggy: 0.1
  reward_noise: 0.1
  discovery: 0.01

# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 10, M = 2, all four frictions together, the bug egg's:
# a tenth of the answers replaced by the landmine (the all-zeros answer), rather than a tenth of the batches (reverse-all).
defaults:
  - override /env: reverse
setting: reverse-all-landmines
env:
  learner_updates: 10000
actors:
  lag: 10
  landmines: 0.1
  reward_noise: 0.1
  discovery: 0.01

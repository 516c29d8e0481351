# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 10, M = 4 (harder: a larger vocabulary), all four frictions together, the bug egg's: a tenth of the answers replaced by the landmine (the all-zeros answer).
defaults:
  - override /env: reverse
setting: reverse-all-landmines-H10M4
env:
  learner_updates: 10000
  length: 10
  vocab: 4
actors:
  lag: 10
  landmines: 0.1
  reward_noise: 0.1
  discovery: 0.01

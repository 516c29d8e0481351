# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 20, M = 2 (harder: longer answers), all four frictions together, the bug egg's: a tenth of the answers replaced by the landmine (the all-zeros answer).
defaults:
  - override /env: reverse
setting: reverse-all-landmines-H20M2
env:
  learner_updates: 10000
  length: 20
  vocab: 2
actors:
  lag: 10
  landmines: 0.1
  reward_noise: 0.1
  discovery: 0.01

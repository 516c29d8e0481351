# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 10, M = 2, a tenth of the answers replaced by the landmine (the all-zeros answer).
defaults:
  - override /env: reverse
setting: reverse-landmines0.1
env:
  learner_updates: 10000
actors:
  landmines: 0.1

# @package _global_
# Frictions setting (+experiment=frictions): the paper's code as it runs (reverse-kappa1-all-landmines-prob1) at
# H = 10, M = 4 (harder: a larger vocabulary): does the gap between methods grow with the task?
defaults:
  - override /env: reverse
setting: reverse-kappa1-all-landmines-prob1-H10M4
env:
  kappa: 1.0
  learner_updates: 10000
  length: 10
  vocab: 4
actors:
  lag: 10
  landmines: 0.1
  reward_noise: 0.1
  discovery: 0.01
  injected_prob: 1.0

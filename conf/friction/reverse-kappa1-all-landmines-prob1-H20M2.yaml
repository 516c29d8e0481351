# @package _global_
# Frictions setting (+experiment=frictions): the paper's code as it runs (reverse-kappa1-all-landmines-prob1) at
# H = 20, M = 2 (harder: a longer answer): does the gap between methods grow with the task?
defaults:
  - override /env: reverse
setting: reverse-kappa1-all-landmines-prob1-H20M2
env:
  kappa: 1.0
  learner_updates: 10000
  length: 20
  vocab: 2
actors:
  lag: 10
  landmines: 0.1
  reward_noise: 0.1
  discovery: 0.01
  injected_prob: 1.0

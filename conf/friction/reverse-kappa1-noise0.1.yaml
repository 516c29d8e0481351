# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 10, M = 2 on egg's shaped reward (env.kappa=1), each reward replaced by a fair coin in {0, 1} with probability 0.1, nothing else.
defaults:
  - override /env: reverse
setting: reverse-kappa1-noise0.1
env:
  kappa: 1.0
  learner_updates: 10000
actors:
  reward_noise: 0.1

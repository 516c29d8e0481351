# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 10, M = 2 on egg's shaped reward (env.kappa=1), an answer replaced by the correct one with probability 0.01 and recorded with probability 1 a token, as egg does; nothing else.
defaults:
  - override /env: reverse
setting: reverse-kappa1-discovery0.01-prob1
env:
  kappa: 1.0
  learner_updates: 10000
actors:
  discovery: 0.01
  injected_prob: 1.0

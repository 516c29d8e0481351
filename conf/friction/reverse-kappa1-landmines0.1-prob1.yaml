# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 10, M = 2 on egg's shaped reward (env.kappa=1), a tenth of the answers replaced by the landmine (the all-zeros answer) and recorded with probability 1 a token, as egg does; nothing else.
defaults:
  - override /env: reverse
setting: reverse-kappa1-landmines0.1-prob1
env:
  kappa: 1.0
  learner_updates: 10000
actors:
  landmines: 0.1
  injected_prob: 1.0

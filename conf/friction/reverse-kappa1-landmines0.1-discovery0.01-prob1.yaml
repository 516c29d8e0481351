# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 10, M = 2 on egg's shaped reward (env.kappa=1), landmines and discoveries alone (no lag, no reward noise), both recorded with probability 1 a token, as egg does: do the discoveries carry DG past the landmines?
defaults:
  - override /env: reverse
setting: reverse-kappa1-landmines0.1-discovery0.01-prob1
env:
  kappa: 1.0
  learner_updates: 10000
actors:
  landmines: 0.1
  discovery: 0.01
  injected_prob: 1.0

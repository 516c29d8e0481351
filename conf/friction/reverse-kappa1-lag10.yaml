# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 10, M = 2 on egg's shaped reward (env.kappa=1), the actors 10 learner updates stale, nothing else.
defaults:
  - override /env: reverse
setting: reverse-kappa1-lag10
env:
  kappa: 1.0
  learner_updates: 10000
actors:
  lag: 10

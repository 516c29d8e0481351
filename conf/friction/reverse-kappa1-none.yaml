# @package _global_
# Frictions setting (+experiment=frictions): token reversal at H = 10, M = 2 with egg's shaped reward (env.kappa=1: the
# fraction of the answer right up to its first error, the default of its reverse_copy task and so of its distributed
# experiment), no friction. The metric stays the greedy answer's exact-match error.
defaults:
  - override /env: reverse
setting: reverse-kappa1-none
env:
  kappa: 1.0
  learner_updates: 10000

# @package _global_
# Frictions setting (+experiment=frictions): the paper's code as it runs by default (egg's experiments/distributed/run.py):
# the shaped reward (env.kappa=1) and the injected answers recorded with probability 1 a token, under all four frictions
# (lag 10, a tenth of the answers the landmine, reward noise 0.1, discovery 0.01).
defaults:
  - override /env: reverse
setting: reverse-kappa1-all-landmines-prob1
env:
  kappa: 1.0
  learner_updates: 10000
actors:
  lag: 10
  landmines: 0.1
  reward_noise: 0.1
  discovery: 0.01
  injected_prob: 1.0

# @package _global_
# Frictions setting (+experiment=frictions): reverse-all-landmines (lag 10, a tenth of the answers the landmine, reward
# noise 0.1, discovery 0.01) with egg's shaped reward (env.kappa=1), the injected answers recorded with the actor
# policy's own log-probability.
defaults:
  - override /env: reverse
setting: reverse-kappa1-all-landmines
env:
  kappa: 1.0
  learner_updates: 10000
actors:
  lag: 10
  landmines: 0.1
  reward_noise: 0.1
  discovery: 0.01

# @package _global_
# Frictions setting (+experiment=frictions), a diagnostic of reverse-kappa1-landmines0.1-prob1 (the landmines alone on egg's
# shaped reward): the learner is told which answers are landmines, their terms dropped from the loss (advantage 0), still in the prompt group's mean reward.
defaults:
  - override /env: reverse
setting: reverse-kappa1-landmines0.1-prob1-exclude-loss
env:
  kappa: 1.0
  learner_updates: 10000
actors:
  landmines: 0.1
  injected_prob: 1.0
  exclude_broken: loss

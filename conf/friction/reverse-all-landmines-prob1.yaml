# @package _global_
# Frictions setting (+experiment=frictions): reverse-all-landmines with egg's convention for the injected answers
# (its sweeps' override_token_prob=1.0): each discovered or landmine answer is recorded with probability 1 a token, not
# with the actor's own log-probability, so an importance ratio (IS, PPO-clip) sees how unlikely the learner finds it.
defaults:
  - override /env: reverse
setting: reverse-all-landmines-prob1
env:
  learner_updates: 10000
actors:
  lag: 10
  landmines: 0.1
  reward_noise: 0.1
  discovery: 0.01
  injected_prob: 1.0

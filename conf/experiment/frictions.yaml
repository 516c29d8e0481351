# @package _global_
# Stale, buggy and noisy actors (docs/results.md, "Stale, buggy and noisy actors"): the learner methods
# of the actor-learner loop (+arm=async_*: DG at eta = 1 and 0.01, the ungated twin, importance-weighted
# PG with the exact behaviour probabilities capped at 10 and uncapped, PPO-clip, V-trace, and on digits
# the supervised floor) under each friction (+friction=<task>-<friction>: conf/friction/, each sets the
# task, its budget and the actors.* options). The default sweep is the digits grid, each friction alone at
# four strengths (lag 0, 10, 100, 1000 learner updates, fixed and uniform; buggy 0, 0.01, 0.1, 0.3; reward
# noise 0, 0.05, 0.1, 0.2), 8 arms x 13 settings x 10 seeds, 3,000 learner updates of 100 images a run:
#   python train.py -m +experiment=frictions                                         # the digits grid
#   python train.py -m +experiment=frictions +friction=digits-none,digits-lag10,digits-lag100,digits-lag1000
#   python train.py -m +experiment=frictions seed=0,1,2,3,4 +arm=async_dg-eta1,async_dg-eta0.01,async_pg,async_is,async_is_uncapped,async_ppo \
#       +friction=reverse-none,reverse-lag10,reverse-buggy0.1,reverse-landmines0.1,reverse-noise0.1,reverse-discovery0.01,reverse-all,\
#       reverse-all-landmines,reverse-all-landmines-prob1,reverse-all-landmines-H10M4,reverse-all-landmines-H20M2,\
#       reverse-kappa1-none,reverse-kappa1-all-landmines,reverse-kappa1-all-landmines-prob1,\
#       reverse-kappa1-all-landmines-prob1-H10M4,reverse-kappa1-all-landmines-prob1-H20M2,\
#       reverse-kappa1-lag10,reverse-kappa1-landmines0.1-prob1,reverse-kappa1-noise0.1,reverse-kappa1-discovery0.01-prob1,\
#       reverse-kappa1-landmines0.1-discovery0.01-prob1
#   python train.py -m +experiment=frictions +arm=async_dg-eta1,async_dg-eta0.01,async_pg,async_is,async_is_uncapped,async_ppo,async_vtrace \
#       +friction=cartpole-none,cartpole-lag10,cartpole-lag100
#   python train.py -m +experiment=frictions seed=0,1,2 +arm=async_dg-eta1,async_pg,async_is,async_ppo,async_vtrace \
#       +friction=cheetah-none,cheetah-lag10,cheetah-lag100
# (10 seeds a cell by default; the results have 10 on digits (5 at reward noise 0.05, 0.2), 5 on CartPole and reversal, 3 at its
# harder sizes and on cheetah-run, whose runs take 6-15 minutes: docs/results.md, "Cut for time", says what was cut.)
# (reverse-all-landmines-prob1 records the injected answers with probability 1, egg's convention, where the others record
# the actor policy's own log-probability; reverse-kappa1-* train on egg's shaped reward, the others on exact reversals; token reversal has no critic, so no V-trace there; the supervised floor is the digits bandit's only;
# cheetah-run needs the dmc extra; reverse-kappa1-landmines0.1-prob1-exclude-baseline and -exclude-loss are diagnostics of the
# landmines alone, the learner told which answers are landmines: actors.exclude_broken).
# Rerunning a command skips finished runs and resumes interrupted ones.
defaults:
  - override /hydra/launcher: joblib
resume: auto
progress: false
checkpoint_every: 500    # learner updates
hydra:
  launcher:
    n_jobs: 2
  sweep:
    dir: results/runs/frictions
    subdir: ${setting}/${method.name}/eta=${eta}/seed=${seed}
  sweeper:
    params:
      seed: range(0,10)
      +friction: >-
        digits-none,digits-lag10,digits-lag100,digits-lag1000,digits-uniform10,digits-uniform100,digits-uniform1000,
        digits-buggy0.01,digits-buggy0.1,digits-buggy0.3,digits-noise0.05,digits-noise0.1,digits-noise0.2
      +arm: async_dg-eta1,async_dg-eta0.01,async_pg,async_is,async_is_uncapped,async_ppo,async_vtrace,async_supervised

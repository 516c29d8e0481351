# @package _global_
# Delightful DQN against DQN beyond MountainCar: CartPole, Acrobot and LunarLander at the
# study's DQN settings, 500 episodes, 10 seeds (eta = 1):
#   python train.py -m +experiment=dqn_study
# Rerunning the command skips finished runs and resumes interrupted ones. The Delightful
# DQN eta sweep (+experiment=dqn_eta_sweep) writes into the same sweep directory.
defaults:
  - override /hydra/launcher: joblib
resume: auto
progress: false
# Populations of 10: one cell's seeds (a DQN member's batched update costs more than a PG member's).
population:
  size: 10
hydra:
  launcher:
    n_jobs: 2
  sweep:
    dir: results/runs/dqn
    subdir: ${env.name}/${method.name}/eta=${eta}/seed=${seed}
  sweeper:
    params:
      seed: range(0,10)
      +cell: cartpole-delight_dqn,cartpole-dqn,acrobot-delight_dqn,acrobot-dqn,lunarlander-delight_dqn,lunarlander-dqn

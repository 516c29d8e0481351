# @package _global_
# Delightful DQN's final performance against eta on CartPole and Acrobot, 10 seeds, beside
# DQN (the eta = 1 and DQN runs are +experiment=dqn_study's, in the same sweep directory):
#   python train.py -m +experiment=dqn_eta_sweep
# Rerunning the command skips finished runs and resumes interrupted ones.
defaults:
  - dqn_study
  - _self_
hydra:
  sweeper:
    params:
      +cell: cartpole-delight_dqn,acrobot-delight_dqn
      eta: 0.1,0.3,1.0,3,10,30

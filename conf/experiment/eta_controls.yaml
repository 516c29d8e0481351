# @package _global_
# The controls for the eta valley, as arms of the eta sweep on CartPole and LunarLander with
# raw advantages, 10 seeds: DPG whose gate uses shuffled surprisals (dpg_shuffled), and
# vanilla REINFORCE with the matched entropy bonus (reinforce_entropy), each at every eta
# of the sweep's DPG arms (the arm sets eta; the method replaces its dpg):
#   python train.py -m +experiment=eta_controls
# Rerunning the command skips finished runs and resumes interrupted ones.
defaults:
  - eta_sweep
  - _self_
hydra:
  sweeper:
    params:
      env: cartpole,lunarlander
      +arm: dpg-eta0.01,dpg-eta0.1,dpg-eta0.3,dpg-eta1,dpg-eta3,dpg-eta10,dpg-eta30,dpg-eta100
      method: dpg_shuffled,reinforce_entropy
      method.normalize_advantage: "false"

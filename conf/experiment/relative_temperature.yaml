# @package _global_
# The scale-free temperature (method=dpg_relative: the gate's temperature is eta x the
# batch's median |chi|) swept like eta, with raw and standardised advantages, on every
# task, 10 seeds, beside the ungated runs (shared with +experiment=eta_sweep):
#   python train.py -m +experiment=relative_temperature
# Rerunning the command skips finished runs and resumes interrupted ones.
defaults:
  - eta_sweep
  - _self_
hydra:
  sweeper:
    params:
      env: cartpole,lunarlander,acrobot,mountaincar
      +arm: dpg_relative-eta0.01,dpg_relative-eta0.03,dpg_relative-eta0.1,dpg_relative-eta0.3,dpg_relative-eta1,dpg_relative-eta3,dpg_relative-eta10,reinforce

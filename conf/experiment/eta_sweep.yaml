# @package _global_
# DPG's final performance against eta, with raw and standardised advantages, 10 seeds each,
# and the ungated runs of both advantage settings as the reference:
#   python train.py -m +experiment=eta_sweep
# Rerunning the command skips finished runs and resumes interrupted ones. The control arms
# (+experiment=eta_controls) and the scale-free temperature (+experiment=relative_temperature)
# write into the same sweep directory, so one report reads all three.
defaults:
  - override /hydra/launcher: joblib
resume: auto
progress: false
# Populations of 20: two arms' 10 seeds each (a group's members share the task and family).
population:
  size: 20
hydra:
  launcher:
    n_jobs: 2
  sweep:
    dir: results/runs/eta_sweep
    subdir: ${env.name}/normalize_advantage=${method.normalize_advantage}/${method.name}/eta=${eta}/seed=${seed}
  sweeper:
    params:
      seed: range(0,10)
      env: cartpole,lunarlander,acrobot
      +arm: dpg-eta0.01,dpg-eta0.1,dpg-eta0.3,dpg-eta1,dpg-eta3,dpg-eta10,dpg-eta30,dpg-eta100,reinforce
      method.normalize_advantage: false,true

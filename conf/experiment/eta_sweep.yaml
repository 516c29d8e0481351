# @package _global_
# DPG's final performance against eta, with raw and standardised advantages, 3 seeds each,
# and the ungated runs of both advantage settings as the reference:
#   python train.py -m +experiment=eta_sweep
# Rerunning the command skips finished runs and resumes interrupted ones.
defaults:
  - override /hydra/launcher: joblib
resume: auto
progress: false
# Populations of 18 runs: three groups per task (the 54 runs of a task share a family)
population:
  size: 18
hydra:
  launcher:
    n_jobs: 2
  sweep:
    dir: results/runs/eta_sweep
    subdir: ${env.name}/normalize_advantage=${method.normalize_advantage}/${method.name}/eta=${eta}/seed=${seed}
  sweeper:
    # Seed outermost: an interrupted sweep has whole grids for the seeds it finished.
    params:
      seed: 0,1,2
      env: cartpole,lunarlander
      +arm: dpg-eta0.01,dpg-eta0.1,dpg-eta0.3,dpg-eta1,dpg-eta3,dpg-eta10,dpg-eta30,dpg-eta100,reinforce
      method.normalize_advantage: false,true

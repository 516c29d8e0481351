# @package _global_
# The controls for the eta valley (issue 13), on the eta sweep's grid with raw advantages:
# DPG whose gate uses shuffled surprisals, and vanilla REINFORCE with the matched entropy
# bonus, each at every eta, 10 seeds; compare with +experiment=eta_sweep's DPG cells:
#   python train.py -m +experiment=eta_controls
# Rerunning the command skips finished runs and resumes interrupted ones. Not yet run here.
defaults:
  - override /hydra/launcher: joblib
resume: auto
progress: false
population:
  size: 16
hydra:
  launcher:
    n_jobs: 2
  sweep:
    dir: results/runs/eta_controls
    subdir: ${env.name}/${method.name}/eta=${eta}/seed=${seed}
  sweeper:
    # Seed outermost: an interrupted sweep has whole grids for the seeds it finished.
    params:
      seed: range(0,10)
      env: cartpole,lunarlander
      method: dpg_shuffled,reinforce_entropy
      eta: 0.01,0.1,0.3,1,3,10,30,100

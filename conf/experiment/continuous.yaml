# @package _global_
# Continuous control: DPG, its vanilla twin and PPO on every continuous task, 5 seeds, each
# task's step budget (conf/env/*.yaml); the policy-gradient arms with standardised
# advantages (PPO standardises its own), Monte-Carlo returns minus the value baseline:
#   python train.py -m +experiment=continuous
# Needs the mujoco extra (pip install -e ".[mujoco]"). Rerunning the command skips
# finished runs and resumes interrupted ones.
defaults:
  - override /hydra/launcher: joblib
resume: auto
progress: false
# Populations of 10: a task's DPG and REINFORCE seeds together; PPO's 5 seeds apart.
population:
  size: 10
hydra:
  launcher:
    n_jobs: 2
  sweep:
    dir: results/runs/continuous
    subdir: ${env.name}/${method.name}/seed=${seed}
  sweeper:
    params:
      seed: range(0,5)
      env: pendulum,lunarlander_continuous,inverted_pendulum,inverted_double_pendulum,halfcheetah
      method: dpg,reinforce,ppo
      method.normalize_advantage: "true"

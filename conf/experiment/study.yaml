# @package _global_
# Every row of the study's Table 3, 5 seeds each, the Table 2 budgets:
#   python train.py -m +experiment=study
# Rerunning the command skips finished runs and resumes interrupted ones.
defaults:
  - override /hydra/launcher: joblib
resume: auto
progress: false
# Populations of 10: each cell's gated and vanilla runs (5 seeds each) train together
population:
  size: 10
hydra:
  launcher:
    n_jobs: 2
  sweep:
    dir: results/runs/study
    subdir: ${env.name}/${method.name}/shaping=${env.reward_shaping}/seed=${seed}
  sweeper:
    params:
      +cell: >-
        cartpole-dpg,cartpole-reinforce,lunarlander-dpg,lunarlander-reinforce,acrobot-dpg,acrobot-reinforce,
        mountaincar-dpg-speed,mountaincar-reinforce-speed,
        mountaincar-dpg-speed_height,mountaincar-reinforce-speed_height,
        mountaincar-dpg-speed_height_goal,mountaincar-reinforce-speed_height_goal,
        mountaincar-delight_dqn,mountaincar-dqn
      seed: 0,1,2,3,4

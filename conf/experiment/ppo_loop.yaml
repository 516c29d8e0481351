# @package _global_
# The delight gate in PPO's own training loop, against PPO (docs/results.md, "The gate in
# PPO's loop"). Four arms trained by one loop, differing in the actor term only: PPO
# (ClipPPOLoss), DG at the paper's eta = 1, DG at eta = 0.01 (outside the valley of the eta
# sweep's standardised-advantage rows: the hard-gate side, where the gate acts most, gate_std
# 0.35-0.48 there, and the eta that won LunarLander; the large-eta side is a constant gate of
# 1/2, plain PG at half the step) and the vanilla twin (ppo_pg); at PPO's epochs (10 on the
# continuous tasks, CleanRL's 4 on the discrete ones), and DG and the twin also at one epoch
# a rollout, so that staleness is an axis. Every task's PPO-loop settings (conf/method/ppo.yaml).
#   python train.py -m +experiment=ppo_loop                                   # everything below
#   python train.py -m +experiment=ppo_loop env=dmc_cheetah_run,dmc_walker_walk +arm=ppo,ppo_dg-eta1,ppo_pg
# (the second: a slice of the grid; docs/results.md gives the order the cells are run in).
# Needs the dmc and mujoco extras. Rerunning the command skips finished runs and resumes
# interrupted ones.
defaults:
  - override /hydra/launcher: joblib
resume: auto
progress: false
checkpoint_every: 10
# A group: one task's DG and vanilla members at one epoch setting (3 arms x 5 seeds); PPO apart.
population:
  size: 15
hydra:
  launcher:
    n_jobs: 2
  sweep:
    dir: results/runs/ppo_loop
    subdir: ${env.name}/${method.name}/epochs=${method.epochs}/eta=${eta}/seed=${seed}
  sweeper:
    params:
      seed: range(0,5)
      env: dmc_cartpole_swingup,dmc_cheetah_run,dmc_finger_spin,dmc_hopper_hop,dmc_pendulum_swingup,dmc_reacher_easy,dmc_walker_walk,pendulum,lunarlander_continuous,inverted_pendulum,inverted_double_pendulum,halfcheetah,cartpole,lunarlander,acrobot
      +arm: ppo,ppo_dg-eta1,ppo_dg-eta0.01,ppo_pg,ppo_dg-eta1-epochs1,ppo_dg-eta0.01-epochs1,ppo_pg-epochs1

# DeepMind Control Suite finger-spin (pip install -e ".[dmc]"): two torques in [-1, 1]; reward 1 in each step the
# finger spins the body faster than 15 rad/s (9 observations).
# 1,000 steps an episode (the suite's time limit: truncated, never terminated), rewards in
# [0, 1] a step. HalfCheetah's budget and settings: 1,000,000 steps, learning rates 3e-4, 1e-3.
name: dmc_finger_spin
id: dm_control/finger-spin-v0
episodes: null
env_steps: 1000000
gamma: 0.99
hidden: 256
lr_policy: 3.0e-4
lr_value: 1.0e-3
reward_shaping: none
# PPO's loop (method=ppo, ppo_dg, ppo_pg; +experiment=ppo_loop): 500,000 steps, half the suite's
# usual 1M, which the preset's cost on two cores forces (docs/results.md, "The gate in PPO's loop").
ppo:
  env_steps: 500000

# Pendulum-v1: continuous torque in [-2, 2], 200 steps an episode (never terminates).
# gamma 0.9 as rl-baselines3-zoo's Pendulum-v1 settings; a 200,000-step budget (1,000
# episodes); the critic's learning rate 3e-3 (its returns are of order -100 from the start).
name: pendulum
id: Pendulum-v1
episodes: null
env_steps: 200000
gamma: 0.9
hidden: 128
lr_policy: 1.0e-3
lr_value: 3.0e-3
reward_shaping: none

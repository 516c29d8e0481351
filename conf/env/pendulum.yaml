# Pendulum-v1 (continuous torque in [-2, 2], 200 steps an episode, never terminates).
name: pendulum
id: Pendulum-v1
episodes: null
env_steps: 200000       # 1000 episodes of 200 steps
gamma: 0.99
hidden: 128
lr_policy: 1.0e-3
lr_value: 1.0e-3
reward_shaping: none

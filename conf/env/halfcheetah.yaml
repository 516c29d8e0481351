# HalfCheetah-v5 (MuJoCo: pip install -e ".[mujoco]"): six torques in [-1, 1], 1,000 steps an
# episode (never terminates). 1,000,000 steps (TorchRL's PPO MuJoCo budget); learning rates 3e-4.
name: halfcheetah
id: HalfCheetah-v5
episodes: null
env_steps: 1000000
gamma: 0.99
hidden: 256
lr_policy: 3.0e-4
lr_value: 1.0e-3
reward_shaping: none

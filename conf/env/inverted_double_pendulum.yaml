# InvertedDoublePendulum-v5 (MuJoCo: pip install -e ".[mujoco]"): force in [-1, 1], up to
# 1,000 steps. 500,000 steps (half of TorchRL's PPO MuJoCo budget); learning rates 3e-4.
name: inverted_double_pendulum
id: InvertedDoublePendulum-v5
episodes: null
env_steps: 500000
gamma: 0.99
hidden: 128
lr_policy: 3.0e-4
lr_value: 1.0e-3
reward_shaping: none

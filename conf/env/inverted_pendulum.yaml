# InvertedPendulum-v5 (MuJoCo: pip install -e ".[mujoco]"): force in [-3, 3], +1 a step
# upright, up to 1,000 steps. 200,000 steps (PPO solves it well within that); the study's
# CartPole network and learning rates.
name: inverted_pendulum
id: InvertedPendulum-v5
episodes: null
env_steps: 200000
gamma: 0.99
hidden: 128
lr_policy: 1.0e-3
lr_value: 1.0e-3
reward_shaping: none

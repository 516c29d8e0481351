# LunarLanderContinuous-v3 (Box2D): two engines' throttles in [-1, 1], up to 1,000 steps an
# episode. The discrete LunarLander's network and learning rates (the study's Table 2);
# 500,000 steps (rl-baselines3-zoo trains PPO for 1,000,000).
name: lunarlander_continuous
id: LunarLanderContinuous-v3
episodes: null
env_steps: 500000
gamma: 0.99
hidden: 256
lr_policy: 3.0e-4
lr_value: 3.0e-4
reward_shaping: none

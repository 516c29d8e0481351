# Acrobot-v1, the study's Table 2.
name: acrobot
id: Acrobot-v1
episodes: 1500
env_steps: null       # no step budget: the episode budget above decides
gamma: 0.99
hidden: 128
lr_policy: 1.0e-3
lr_value: 1.0e-3
reward_shaping: none

# LunarLander-v3, the study's Table 2.
name: lunarlander
id: LunarLander-v3
episodes: 2000
env_steps: null       # no step budget: the episode budget above decides
gamma: 0.99
hidden: 256
lr_policy: 3.0e-4
lr_value: 3.0e-4
reward_shaping: none

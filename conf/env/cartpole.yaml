# CartPole-v1, the study's Table 2.
name: cartpole
id: CartPole-v1
episodes: 1500
env_steps: null       # no step budget: the episode budget above decides
gamma: 0.99
hidden: 128
lr_policy: 1.0e-3        # policy (PG) or Q-network (DQN)
lr_value: 1.0e-3         # critic (PG)
reward_shaping: none

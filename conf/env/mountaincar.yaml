# MountainCar-v0, the study's Table 2 (its value learning rate is not given; 1e-3 as elsewhere).
name: mountaincar
id: MountainCar-v0
episodes: 1500
env_steps: null       # no step budget: the episode budget above decides
gamma: 0.99
hidden: 128
lr_policy: 1.0e-3
lr_value: 1.0e-3
# The study's section 4.4 variants: none | speed | speed_height | speed_height_goal.
# speed_height_goal (10|v| + h(x) - 1, +100 at the goal) is its DQN setting (section 5.2).
reward_shaping: speed_height_goal
# PPO's loop here (method=ppo, ppo_dg, ppo_pg; conf/method/ppo.yaml reads these): CleanRL's
# classic-control ppo.py, one env per member (its 4 envs x 128 steps as one 512-step rollout):
# 4 epochs of 4 minibatches (128 samples), Adam at 2.5e-4 annealed to 0, GAE lambda 0.95,
# clip 0.2, entropy coef 0.01, value coef 0.5; 500,000 steps, CleanRL's total_timesteps
# in place of the episode budget above.
ppo:
  episodes: null
  env_steps: 500000
  rollout_steps: 512
  epochs: 4
  minibatch_size: 128
  lr: 2.5e-4
  gae_lambda: 0.95
  clip_epsilon: 0.2
  critic_coef: 0.5
  entropy_coef: 0.01

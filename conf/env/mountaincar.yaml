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

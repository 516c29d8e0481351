# Delightful DQN (the study's section 5): double-DQN targets, gate on |delta| * surprisal.
name: delight_dqn
family: dqn
gate: sigmoid
threshold: 0.0
temperature: absolute    # absolute: the gate's temperature is eta | relative: eta x the batch's median |chi| (scale-free)
temperature_floor: 1.0e-6   # relative: the least median |chi| used
double_dqn: true
loss_function: l2
target_update_episodes: 10   # hard copy of the online network every 10 episodes
learning_starts: 1000        # env steps of experience before the first update
diagnostics_every: 10        # updates between gate diagnostics (the loss is logged from every update)
epsilon:                     # per episode: max(end, start * decay ** episode)
  start: 1.0
  end: 0.01
  decay: 0.995

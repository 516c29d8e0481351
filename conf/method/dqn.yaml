# Vanilla (double) DQN: Delightful DQN with the gate switched off, nothing else changed.
defaults:
  - delight_dqn
  - _self_
name: dqn
gate: none

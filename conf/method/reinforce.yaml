# Vanilla REINFORCE with a value baseline: DPG with the gate switched off, nothing else changed.
defaults:
  - dpg
  - _self_
name: reinforce
gate: none

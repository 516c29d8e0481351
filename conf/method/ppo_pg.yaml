# Plain policy gradient in PPO's own loop: method=ppo_dg with the gate switched off (w = 1),
# nothing else changed; PPO without its ratio and clipping. Shares a population with ppo_dg.
defaults:
  - ppo_dg
  - _self_
name: ppo_pg
gate: none

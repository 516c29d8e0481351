# Delightful policy gradient: the study's actor-critic REINFORCE with the delight gate.
name: dpg
family: pg
gate: sigmoid            # sigmoid | hard | none
threshold: 0.0
normalize_advantage: false   # true: standardise A per batch before gating (not the study's method)
surprisal_clip: null
loss_critic_type: l2

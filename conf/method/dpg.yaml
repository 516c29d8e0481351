# Delightful policy gradient: the study's actor-critic REINFORCE with the delight gate.
name: dpg
family: pg
gate: sigmoid            # sigmoid | hard | none
threshold: 0.0
temperature: absolute    # absolute: the gate's temperature is eta | relative: eta x the batch's median |chi| (scale-free)
temperature_floor: 1.0e-6   # relative: the least median |chi| used
normalize_advantage: false   # true: standardise A per batch before gating (not the study's method)
surprisal_clip: auto       # auto: 10 on continuous tasks (a density above 1 makes l < 0), none on discrete | a number | null
advantage: mc               # mc: Monte-Carlo returns minus the value baseline (the study's) | gae: TorchRL's GAE
gae_lambda: 0.95            # advantage=gae only
surprisal_pairing: own      # own | shuffled (control: delight from the batch's surprisals, permuted)
entropy_bonus: none         # none | matched (control: minus beta H(pi), beta = E[A^2] / (2 eta))
loss_critic_type: l2

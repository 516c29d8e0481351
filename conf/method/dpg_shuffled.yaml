# Control: DPG whose gate uses the batch's surprisals permuted among its terms, so a
# term's weight no longer depends on its own action's rarity (same distribution of l).
defaults:
  - dpg
  - _self_
name: dpg_shuffled
surprisal_pairing: shuffled

# Control: vanilla REINFORCE plus the entropy bonus the gate's linear regime implies,
# beta * H(pi) with beta = E[A^2] / (2 eta) per batch (eta as for DPG).
defaults:
  - reinforce
  - _self_
name: reinforce_entropy
entropy_bonus: matched

# @package _global_
# eta sweep reference arm: the ungated twin (eta has no effect; kept at 1).
defaults:
  - override /method: reinforce
eta: 1.0

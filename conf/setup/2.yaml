# @package _global_
# Setup 2 (paper Table IV): heuristic action selection, learned SAC push policy.
defaults:
  - override /push: learned
  - override /asp: heuristic
setup:
  id: 2

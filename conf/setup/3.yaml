# @package _global_
# Setup 3 (paper Table IV): learned DQN action selection, free space push policy.
defaults:
  - override /push: fsp
  - override /asp: learned
setup:
  id: 3

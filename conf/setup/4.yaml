# @package _global_
# Setup 4 (paper Table IV): learned DQN action selection and learned SAC push policy.
defaults:
  - override /push: learned
  - override /asp: learned
setup:
  id: 4

# @package _global_
# Setup 1 (paper Table IV): the original Mechanical Search pipeline. The grasp slot is the grasp group's choice
# (default analytic; grasp=learned for the learned one).
defaults:
  - override /push: fsp
  - override /asp: heuristic
setup:
  id: 1

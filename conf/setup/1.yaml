# @package _global_
# Setup 1 (paper Table IV): the original Mechanical Search pipeline. The grasp slot is the grasp group's choice
# (default learned, the shipped grasp network; grasp=analytic for the antipodal planner).
defaults:
  - override /push: fsp
  - override /asp: heuristic
setup:
  id: 1

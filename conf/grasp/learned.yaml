# @package _global_
# Grasp slot: the learned grasp-quality network (learned_grasp.*, and grasp.* for the planner's candidates).
setup:
  grasp: learned

# @package _global_
# Action-selection slot: the learned selection over every visible object's grasp and push (selection.*; setup 5).
setup:
  asp: selection

# @package _global_
# Setup 5 (beyond the paper): a learned selection of (object, action) over all visible objects, learned push,
# learned grasp (mssearch/policies/learned/selection.py).
defaults:
  - override /grasp: learned
  - override /push: learned
  - override /asp: selection
setup:
  id: 5

# @package _global_
# Push slot: the learned SAC push policy (push.checkpoint; fsp.distance is every push's length).
setup:
  push: learned

# @package _global_
# SAC push policy (paper §VI-C): heaps of 10, 12k episodes of 5 pushes, 5 updates per step.
push_env:
  heap: 10
train:
  episodes: 12000
  updates_per_step: 5
  batch_size: 256
  buffer_size: 100000
  init_random_steps: 1000
  lr: 0.0003
  gamma: 0.9
  alpha_init: 0.1

# @package _global_
# SAC push policy (paper §VI-C): heaps of 10, 12k episodes of 5 pushes, 5 updates per step.
# The rest is what made a run learn on this machine (run 11, docs/push_training/README.md): the bin-wall check in
# the loop (pushes into a wall replaced by clear perturbations), D4 augmentation of the replay samples, a critic on
# the one-step reward (gamma 0; the paper gives no discount: 5 pushes an episode and Eq. 1 rewards each push's own
# change in free space), and 10,000 random pushes before the first update: a critic fitted to 2,868 random pushes
# chose worse than random, one fitted to 10,545 chose better than any baseline.
push_env:
  heap: 10
train:
  episodes: 12000
  updates_per_step: 5
  batch_size: 256
  buffer_size: 100000
  init_random_steps: 10000
  lr: 0.0003
  gamma: 0.0
  alpha_init: 0.1
  wall_projection: true
  symmetry: true

# @package _global_
# DQN action selection policy (paper §VI-C): heaps of 20, 300 episodes of at most 25 steps, 20 updates per step.
heap: 20
train:
  episodes: 300
  updates_per_step: 20
  batch_size: 128
  buffer_size: 50000
  init_random_steps: 200
  lr: 0.0001
  gamma: 0.99
  eps_init: 1.0
  eps_end: 0.05
  eps_steps: 2000
  checkpoint_every: 100
  eval_every: 1000
  eval_episodes: 10

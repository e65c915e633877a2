# @package _global_
# Tiny sizes for a quick end-to-end check (about a minute per command).
heap: 5
eval:
  episodes: 2
bench:
  repeats: 2
  episodes: 4
  sweep_episodes: 1
train:
  workers: 1
  eval_episodes: 1
sac:
  episodes: 8
  updates_per_step: 1
  batch_size: 16
  buffer_size: 1000   # the replay is saved at its full capacity with every checkpoint
  init_random_steps: 10
  checkpoint_every: 20
  eval_every: 40
dqn:
  episodes: 8
  updates_per_step: 1
  batch_size: 16
  buffer_size: 1000
  init_random_steps: 10
  checkpoint_every: 20
  eval_every: 40
asp_env:
  heap: 5
  max_steps: 5
grasp_data:
  heaps: [5]
  states: 2
  candidates: 2
  max_actions: 2
grasp_train:
  epochs: 2
selection_data:
  heaps: [5]
  episodes: 2
  max_actions: 3
selection_train:
  updates: 20
  batch_size: 8
  log_every: 10
  checkpoint_every: 10

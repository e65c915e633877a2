# @package _global_
# A SLURM cluster through Hydra's submitit launcher: one array job per sweep point.
#   mssearch eval -m setup=1,2,3,4 heap=10,20 +cluster=slurm hydra.launcher.partition=NAME
# Each job evaluates its setup x heap with one simulation worker per allocated CPU (eval.workers=0 counts the
# allocation). Any field of the launcher can be overridden: hydra.launcher.timeout_min=240, ...
defaults:
  - override /hydra/launcher: submitit_slurm

hydra:
  launcher:
    partition: null          # your cluster's partition (required by most clusters)
    timeout_min: 120         # wall time per job; 100 episodes of a heap of 20 take ~10 min on 8 CPUs
    cpus_per_task: 8
    mem_gb: 16
    nodes: 1
    tasks_per_node: 1
    array_parallelism: 8     # the eight jobs of the paper's sweep at once
    submitit_folder: ${hydra.sweep.dir}/.submitit/%j

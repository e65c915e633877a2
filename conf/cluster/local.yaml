# @package _global_
# The submitit path on this machine (jobs as local processes), e.g. to try a cluster sweep before submitting it:
#   mssearch eval -m setup=1,2 heap=10 +cluster=local
defaults:
  - override /hydra/launcher: submitit_local

hydra:
  launcher:
    timeout_min: 120
    cpus_per_task: 1
    submitit_folder: ${hydra.sweep.dir}/.submitit/%j

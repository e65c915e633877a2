# The root config of every mssearch command. Schemas: mssearch/config.py (typed; a typo fails at once).
defaults:
  - base_config
  - setup: "1"
  - sim: default
  - objects: builtin
  - train: push
  - _self_

seed: 0
heap: 10

hydra:
  job:
    name: ${command}
    chdir: false
  run:
    dir: outputs/${command}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: outputs/multirun/${command}/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: setup${setup.id}_heap${heap}_${hydra.job.num}

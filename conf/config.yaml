# The root config of every mssearch command. Schemas and their defaults: mssearch/config.py (typed; a typo fails at
# once). Presets change only what differs; command-line overrides win over both.
defaults:
  - base_config
  - _self_
  # The setup's components, one group per slot (conf/grasp, conf/push, conf/asp); a setup overrides them in its
  # defaults list, and grasp=NAME / push=NAME / asp=NAME on the command line has the last word.
  - grasp: learned
  - push: fsp
  - asp: heuristic
  - setup: "1"
  - sim: default
  - objects: builtin
  # The command's own sections (conf/command/<command>.yaml); the command line chooses it.
  - command: render


hydra:
  job:
    name: ${command}
    chdir: false
  run:
    dir: outputs/${command}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  # A sweep resumes when run again into the same dir (hydra.sweep.dir=DIR): job numbers follow the overrides.
  sweep:
    dir: outputs/multirun/${command}/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: setup${setup.id}_heap${heap}_${hydra.job.num}
  # At the end of an eval sweep, the merged report goes to <sweep dir>/report (mssearch/eval/sweep.py).
  callbacks:
    sweep_report:
      _target_: mssearch.eval.sweep.SweepReport

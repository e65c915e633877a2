command: eval
seed: 0
heap: 20
setup:
  id: 2
  asp: heuristic
  push: learned
  grasp: learned
sim:
  gui: false
  time_step: 0.004166666666666667
  kinematic_transit: true
  kinematic_carry: true
  early_end: true
  descend_speed: 0.2
  push_speed: 0.1
  grasp_solver_iterations: 100
  camera:
    width: 640
    height: 480
objects:
  source: builtin
  root: null
  scale: 1.0
  mass: null
  targets: null
perception:
  min_target_pixels: 50
grasp:
  centres: 8
  angles: 10
  friction: 0.8
  friction_low: 0.5
  perturbations: 50
  robust_candidates: 2
  centre_noise: 0.004
  angle_noise_deg: 8.0
  width_margin: 0.006
  clearance: -0.008
  max_depth: 0.03
  min_depth: 0.006
  edge_sigma_px: 1.5
  seed: 0
learned_grasp:
  checkpoint: null
  samples: 32
  planned: 3
  reach: 8
selection:
  checkpoint: null
  grasp_threshold: 0.0
fsp:
  distance: 0.1
  behind: 0.02
  clearance: 0.004
  expected_shift: 0.05
asp:
  grasp_threshold: null
  push_threshold: 0.3
  checkpoint: null
push:
  checkpoint: docs/push_training/run12/push_policy.pt
eval:
  episodes: 200
  split: validation
  workers: 2
  threads: 1
  seeds: null
  record: 0
  max_actions: 25
  progress: false
  observations: false
  oracle:
    candidates: 0
    tilted: 32
    grasps:
    - analytic
    - learned
    exhaustive: false
    every: 1
    networks: {}
report: null
bench: null
train: null
sac: null
push_env: null
dqn: null
asp_env: null
grasp_data: null
grasp_train: null
selection_data: null
selection_train: null

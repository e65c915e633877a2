# The physics world (mssearch/config.py: SimConfig). Measured trade-offs: shared/notes/pybullet.md.
gui: false
time_step: 0.004166666666666667   # 240 Hz; 120 Hz hurts grasps of thin objects, 60 Hz interpenetrates
settle_solver_iterations: 50
action_solver_iterations: 20
grasp_solver_iterations: 100       # squeeze, lift and carry of a grasp: at 20 the 6 g sponge spins out (docs/history.md)
settle_max_seconds: 5.0           # paper §VI-B: 5 s to settle; stops early once every object is at rest
kinematic_transit: true           # contact-free arm transit by setting joint states
kinematic_carry: true             # after a lift proved the grasp, carry arm and object kinematically
release_clearance: 0.01           # lower a delivered target to 1 cm above the table before opening the fingers
release_max_seconds: 3.0          # success is judged once the released object is at rest, or after this bound
camera:
  width: 640
  height: 480
  fov_v_deg: 63.9                 # fx = fy ~ 385 px at 640x480, like the D435 depth stream
  position: [0.5, 0.0, 0.62]
  target: [0.5, 0.0, 0.0]
bin:
  center: [0.5, 0.0]
  inner_size: [0.40, 0.50]
  wall_height: 0.12               # 12 cm walls keep >97% of objects in and let the hand reach the floor
  wall_thickness: 0.02
  floor_thickness: 0.02

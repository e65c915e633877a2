# Everything in physics: no kinematic transit, no kinematic carry (the benchmark's reference).
defaults:
  - default
  - _self_
kinematic_transit: false
kinematic_carry: false

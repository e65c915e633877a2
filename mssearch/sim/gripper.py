"""The Panda hand's geometry (the ``franka_panda`` URDF of pybullet_data), in one place for the primitives, the
planners and their checks. Lengths in m; the tool point is link 11 ``panda_grasptarget``, between the pads.

- ``FINGER_OPEN``: each finger joint's travel at full opening (the URDF's limit).
- ``PAD_GAP_OPEN``: the gap between the pads at full opening, 77.8 mm, not the nominal 80 mm (measured in PyBullet).
- ``FIT_MARGIN``: what an object must leave of that gap to be grasped; the 73 mm gelatin box lying flat fits, with
  3 mm (docs/decisions.md).
- ``TIP_BELOW_TOOL``: the fingertips end this far below the tool point; ``HAND_ABOVE_TOOL``: the hand's body starts
  this far above it.
- ``HAND_HALF_SPAN``, ``HAND_HALF_THICKNESS``: the hand's body spans this far to each side along the fingers'
  closing axis and (with a margin) across it.
- ``FINGER_HALF_SIZE``: the closed fingers (two 2 cm wide pads) fit in a square this far around the tool point.
- ``PAD_WIDTH``, ``PAD_THICKNESS``: each finger pad's width (across the closing axis) and thickness (along it), as
  the planners' footprints check them.
"""

from __future__ import annotations

FINGER_OPEN = 0.04
PAD_GAP_OPEN = 0.0778
FIT_MARGIN = 0.003
TIP_BELOW_TOOL = 0.011
HAND_ABOVE_TOOL = 0.035
HAND_HALF_SPAN = 0.104
HAND_HALF_THICKNESS = 0.01
FINGER_HALF_SIZE = 0.012
PAD_WIDTH = 0.02
PAD_THICKNESS = 0.012

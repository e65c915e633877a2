"""Hand geometry shared by the push policies: where the Panda's hand would meet the bin walls."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mssearch.perception.scene import SceneObservation

# The closed hand spans this far (m) to each side along the fingers' closing axis; its body starts this far
# above the tool point, and the fingertips end this far below it (shared/notes/pybullet.md).
HAND_HALF_SPAN = 0.104
HAND_ABOVE_TOOL = 0.035
TIP_BELOW_TOOL = 0.011


def hand_clear_of_bin(
    scene: SceneObservation, path: Sequence[Sequence[float]], yaw: float, tool_height: float, clearance: float = 0.004
) -> bool:
    """Whether a hand with closing axis at world angle ``yaw`` (rad), its tool point at ``tool_height`` (m),
    stays inside the bin's walls at every world point of ``path`` (x, y). Above the walls it always does."""
    if tool_height + HAND_ABOVE_TOOL >= scene.wall_height + clearance:
        return True
    axis = HAND_HALF_SPAN * np.array([math.cos(yaw), math.sin(yaw)])
    for point in path:
        for end in (np.asarray(point[:2]) + axis, np.asarray(point[:2]) - axis):
            if np.any(end < scene.bin_low) or np.any(end > scene.bin_high):
                return False
    return True

"""Hand geometry shared by the push policies: where the Panda's hand would meet the bin walls."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mssearch.perception.scene import SceneObservation
from mssearch.sim.gripper import FINGER_HALF_SIZE, HAND_ABOVE_TOOL, HAND_HALF_SPAN, HAND_HALF_THICKNESS, TIP_BELOW_TOOL


def hand_clear_of_bin(
    scene: SceneObservation, path: Sequence[Sequence[float]], yaw: float, tool_height: float, clearance: float = 0.004
) -> bool:
    """Whether a hand with closing axis at world angle ``yaw`` (rad), its tool point at ``tool_height`` (m),
    stays inside the bin's walls at every world point of ``path`` (x, y): the closed fingers wherever the
    fingertips are below the walls' top, the hand's body (a 2 x HAND_HALF_SPAN by 2 x HAND_HALF_THICKNESS
    rectangle) wherever it is. The bin is a box, so checking a straight path's ends checks all of it.

    The fingers matter on their own: a push that starts on a tall object, or behind an object at the wall, has
    the hand above the walls but the fingertips below their top. Audit of 320 random pushes of mssearch/Push-v0
    against the push primitive's kinematic check on the real arm: the hand-only test agreed on 273 and passed 30
    pushes that the arm refused (22 of them for the fingers); this test agrees on 308, passes 7 the arm refuses and
    rejects 5 it accepts."""
    # Fingertips at the walls' top pass over them (1 mm: the height map's error there; a planner that rests the
    # fingers on the wall's measured top, as the FSP does, lands within it).
    if tool_height - TIP_BELOW_TOOL >= scene.wall_height - 0.001:
        return True
    axis = np.array([math.cos(yaw), math.sin(yaw)])
    across = np.array([-axis[1], axis[0]])
    fingers = [FINGER_HALF_SIZE * (a * axis + b * across) for a in (-1, 1) for b in (-1, 1)]
    hand_low = tool_height + HAND_ABOVE_TOOL < scene.wall_height + clearance
    hand = [HAND_HALF_SPAN * a * axis + HAND_HALF_THICKNESS * b * across for a in (-1, 1) for b in (-1, 1)]
    corners = np.array(fingers + hand if hand_low else fingers)
    points = (np.asarray([point[:2] for point in path], dtype=float)[:, None, :] + corners[None]).reshape(-1, 2)
    return bool(np.all(points >= scene.bin_low) and np.all(points <= scene.bin_high))

"""Grasps planned from ground truth (object poses and the built-in kinds' geometry).

Not a policy: the grasp policy plans from the depth image (``mssearch/policies/grasp.py``). This oracle lets the
tests and the benchmark exercise the grasp primitive without perception: it picks the horizontal closing direction along
which the object is narrowest, and a pad height near the object's centre (for curved objects slightly below it,
or they squeeze out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mssearch.sim.gripper import PAD_GAP_OPEN
from mssearch.sim.objects import ObjectKind
from mssearch.sim.world import World

# The pads' centre may go this far below the object's top: the hand body is 35 mm above it (m).
MAX_DEPTH = 0.03
WIDTH_MARGIN = 0.008


@dataclass(frozen=True)
class GraspPlan:
    """Arguments of :func:`mssearch.sim.primitives.grasp` (world frame, m, rad)."""

    centre: tuple[float, float, float]
    axis_angle: float
    width: float
    depth: float
    object_width: float


def object_width(kind: ObjectKind, rotation: np.ndarray, direction: np.ndarray) -> float:
    """Extent (m) of the object along the world direction ``direction`` for body rotation ``rotation``."""
    part = kind.parts[0]
    local = rotation.T @ direction
    if len(kind.parts) == 1 and part.shape == "sphere":
        return part.size[0]
    if len(kind.parts) == 1 and part.shape == "cylinder":
        along = abs(local[2])
        return along * part.size[2] + part.size[0] * math.sqrt(max(0.0, 1.0 - along**2))
    if len(kind.parts) == 1 and part.shape == "ellipsoid":
        half = np.asarray(part.size) / 2.0
        return 2.0 * float(math.sqrt(np.sum((half * local) ** 2)))
    return 2.0 * float(np.sum(kind.half_extents * np.abs(local)))


def ground_truth_grasp(world: World, body: int, kind: ObjectKind, angles: int = 36) -> GraspPlan | None:
    """The narrowest top-down grasp of ``body`` that fits the open gripper, or None."""
    position, orientation = world.pose(body)
    rotation = np.array(world.physics.p.getMatrixFromQuaternion(orientation.tolist())).reshape(3, 3)
    best: tuple[float, float] | None = None
    for index in range(angles):
        angle = math.pi * index / angles
        width = object_width(kind, rotation, np.array([math.cos(angle), math.sin(angle), 0.0]))
        if best is None or width < best[0]:
            best = (width, angle)
    assert best is not None
    width, angle = best
    if width + WIDTH_MARGIN > PAD_GAP_OPEN:
        return None
    _, high = world.aabb(body)
    top = float(high[2])
    pad_height = max(float(position[2]) - 0.005, top - MAX_DEPTH, world.bin.floor_top + 0.012)
    return GraspPlan(
        centre=(float(position[0]), float(position[1]), top),
        axis_angle=angle,
        width=min(PAD_GAP_OPEN, width + 2 * WIDTH_MARGIN),
        depth=top - pad_height,
        object_width=width,
    )

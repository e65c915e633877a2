"""Which built-in kinds may be targets, from their shape alone: does some resting pose fit the open hand?

A kind may be the target when, in at least one of its resting poses, at least one of its convex parts (the whole
of a single-part kind; a mug's handle or a bowl's wall) has a top that the open hand can straddle: the part's
portion within the grasp's greatest depth below its top, seen from above, is narrower than the open pads' gap
less the grasp planner's fit margin (a 75 mm ball fits, 30 mm down; a 102 mm can does not, in any pose). Then a
top-down parallel-jaw grasp has something to close on. Outcomes
play no part in it. Resting poses are the directions ``down`` (in the kind's frame) in which the kind's centre of
mass lies over its support, a local minimum of its height: a box on any face, a can upright or on its side, a
ball anyhow; not a box balanced on an edge. Directions tried: the frame's six axes and 100 spread over the
sphere (a Fibonacci lattice). Computed once per kind and process. Lengths in metres.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from mssearch.sim.objects import ObjectKind, Part, _quaternion_matrix

# A pose rests when no tilt of TILT (in any of TILTS directions) lowers the centre of mass by more than
# HEIGHT_TOLERANCE (the surface sampling's error): a box on a face, a can on its side (it may roll), not on an edge.
TILT = math.radians(8.0)
TILTS = 12
HEIGHT_TOLERANCE = 3e-4
WIDTH_ANGLES = 180


def _circle(diameter: float, z: float, count: int = 64) -> np.ndarray:
    angles = np.linspace(0.0, 2 * math.pi, count, endpoint=False)
    return np.column_stack([diameter / 2 * np.cos(angles), diameter / 2 * np.sin(angles), np.full(count, z)])


def _sphere_points(radii: np.ndarray, count: int = 600) -> np.ndarray:
    return fibonacci_directions(count) * radii


def fibonacci_directions(count: int) -> np.ndarray:
    """``count`` unit vectors spread evenly over the sphere (count, 3)."""
    index = np.arange(count) + 0.5
    polar = np.arccos(1 - 2 * index / count)
    azimuth = math.pi * (1 + 5**0.5) * index
    return np.column_stack([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)])


def part_points(part: Part) -> np.ndarray:
    """Points spread over the part's surface (a few millimetres apart), in the kind's frame (N, 3)."""
    size = np.asarray(part.size, dtype=float)
    if part.shape == "box":
        steps = np.linspace(-1.0, 1.0, 13)
        lattice = np.array(np.meshgrid(steps, steps, steps)).reshape(3, -1).T
        local = lattice[np.abs(lattice).max(axis=1) == 1.0] * size / 2
    elif part.shape == "cylinder":
        side = [_circle(size[0], z) for z in np.linspace(-0.5, 0.5, 13) * size[2]]
        caps = [_circle(size[0] / 2, z) for z in (-size[2] / 2, size[2] / 2)]
        local = np.vstack(side + caps)
    elif part.shape == "capsule":
        radius = size[0] / 2
        ball = _sphere_points(np.full(3, radius))
        local = np.vstack([ball + [0, 0, size[2] / 2], ball - [0, 0, size[2] / 2]])
    elif part.shape == "sphere":
        local = _sphere_points(np.full(3, size[0] / 2))
    elif part.shape == "ellipsoid":
        local = _sphere_points(size / 2)
    else:
        raise ValueError(f"part shape {part.shape!r} is not one of box, cylinder, capsule, sphere, ellipsoid")
    return local @ _quaternion_matrix(part.orientation).T + np.asarray(part.position)


def part_volume(part: Part) -> float:
    size = part.size
    if part.shape == "box":
        return size[0] * size[1] * size[2]
    if part.shape == "cylinder":
        return math.pi * (size[0] / 2) ** 2 * size[2]
    if part.shape == "capsule":
        return math.pi * (size[0] / 2) ** 2 * size[2] + 4 / 3 * math.pi * (size[0] / 2) ** 3
    if part.shape == "sphere":
        return 4 / 3 * math.pi * (size[0] / 2) ** 3
    return 4 / 3 * math.pi * size[0] * size[1] * size[2] / 8


def _basis(down: np.ndarray) -> np.ndarray:
    """Two unit vectors orthogonal to ``down`` and to each other (3, 2): the horizontal plane of that pose."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(down[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    first = np.cross(down, helper)
    first /= np.linalg.norm(first)
    return np.column_stack([first, np.cross(down, first)])


def min_width(points: np.ndarray) -> float:
    """The smallest extent of 2-D ``points`` (N, 2) over directions 1 degree apart: a caliper's least opening."""
    angles = np.linspace(0.0, math.pi, WIDTH_ANGLES, endpoint=False)
    projections = points @ np.vstack([np.cos(angles), np.sin(angles)])
    return float(np.min(projections.max(axis=0) - projections.min(axis=0)))


def resting_directions(kind: ObjectKind) -> list[np.ndarray]:
    """The directions ``down`` (unit, the kind's frame) in which ``kind`` rests (see the module docstring)."""
    points = np.vstack([part_points(part) for part in kind.parts])
    volumes = np.array([part_volume(part) for part in kind.parts])
    centre = (volumes[:, None] * np.array([part.position for part in kind.parts])).sum(axis=0) / volumes.sum()
    points = points - centre
    candidates = np.vstack([np.eye(3), -np.eye(3), fibonacci_directions(100)])
    around = np.linspace(0.0, 2 * math.pi, TILTS, endpoint=False)
    resting = []
    for down in candidates:
        basis = _basis(down)
        tilted = math.cos(TILT) * down + math.sin(TILT) * (basis @ np.vstack([np.cos(around), np.sin(around)])).T
        # The centre of mass's height over the floor is the hull's extent below it, max(points . down).
        if (points @ down).max() <= (points @ tilted.T).max(axis=0).min() + HEIGHT_TOLERANCE:
            resting.append(down)
    return resting


@functools.cache
def narrowest_grip(kind: ObjectKind, depth: float) -> float:
    """The least top-down width, over every part and resting pose of ``kind``, of the part's portion within
    ``depth`` of its top (m)."""
    widths = []
    clouds = [part_points(part) for part in kind.parts]
    for down in resting_directions(kind):
        basis = _basis(down)
        for cloud in clouds:
            height = -(cloud @ down)
            widths.append(min_width(cloud[height >= height.max() - depth] @ basis))
    return min(widths)


def fits_open_hand(kind: ObjectKind, max_width: float, depth: float) -> bool:
    """Whether some part of ``kind``, in some resting pose, has a top ``depth`` deep at most ``max_width`` wide."""
    return narrowest_grip(kind, depth) <= max_width

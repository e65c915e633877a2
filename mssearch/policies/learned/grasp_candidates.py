"""Planar parallel-jaw grasp candidates on the depth image: what the learned grasp policy scores and what the
grasp data labels (``mssearch/rl/grasp/labels.py``), in one place so that both see the same candidates."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from mssearch.config import GraspConfig
from mssearch.perception.masks import box_and_pixels
from mssearch.perception.scene import SceneObservation
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.sim.gripper import PAD_GAP_OPEN

MIN_PIXELS = 50  # objects with fewer visible pixels get no candidates
FLOOR_CLEARANCE = 0.012  # m: the pads' centre stays this far above the bin floor (the planner's bound)


@dataclass
class Candidate:
    """A planar grasp in the image: centre (u, v), closing-axis image angle (rad), opening (m, pad gap), the
    pads' centre height (m, world z) and the object's top along the axis (m); top-down, or tilted by ``tilt``
    (about, across the closing axis, rad: ``primitives.grasp``)."""

    centre_uv: tuple[float, float]
    angle: float
    opening: float
    pad_height: float
    top: float
    tilt: tuple[float, float] = (0.0, 0.0)


def sample_candidates(
    scene: SceneObservation, ooi: int, rng: np.random.Generator, count: int, grasp: GraspConfig
) -> list[Candidate]:
    """``count`` candidates on object ``ooi``: centres on its mask (half near its edges, half anywhere on it),
    uniform axis angles; the opening spans the mask along the axis plus ``grasp.width_margin`` a side (the open
    pads' full 77.8 mm where it is wider); the pads ``grasp.min_depth`` to ``grasp.max_depth`` below the top."""
    mask = scene.masks.get(ooi)
    if count < 1 or mask is None or np.count_nonzero(mask) < MIN_PIXELS:
        return []
    # The mask's pixels, and its edge (mask pixels with a 4-neighbour off it) found in its bounding box: the same
    # pixels in the same (row-major) order as on the whole image, at a fraction of the cost.
    (top, bottom, left, right), rows, cols = box_and_pixels(mask)
    box = mask[top:bottom, left:right]
    padded = np.pad(box, 1)
    interior = padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:]
    edge_rows, edge_cols = np.nonzero(box & ~interior)
    edge_rows, edge_cols = edge_rows + top, edge_cols + left
    draws = []
    for index in range(count):  # the draws in the order the training data drew them, one candidate at a time
        if index % 2 == 0 and len(edge_rows):
            pick = rng.integers(len(edge_rows))
            centre = np.array([edge_cols[pick], edge_rows[pick]], dtype=float)
        else:
            pick = rng.integers(len(rows))
            centre = np.array([cols[pick], rows[pick]], dtype=float)
        centre += rng.uniform(-0.5, 0.5, 2)
        angle = float(rng.uniform(0.0, math.pi))
        draws.append((centre, angle, float(rng.uniform(grasp.min_depth, grasp.max_depth))))
    widths, tops = _extents(scene, mask, np.array([d[0] for d in draws]), [d[1] for d in draws])
    candidates = []
    for (centre, angle, depth), width, top in zip(draws, widths, tops):
        opening = min(PAD_GAP_OPEN, float(width) + 2 * grasp.width_margin)
        pad_height = max(float(top) - depth, scene.floor_height + FLOOR_CLEARANCE)
        candidates.append(Candidate((float(centre[0]), float(centre[1])), angle, opening, pad_height, float(top)))
    return candidates


def tilted_candidates(candidates: list[Candidate], rng: np.random.Generator, max_tilt: float) -> list[Candidate]:
    """``candidates`` with tilted approaches: about and across the closing axis, each uniform in
    [-``max_tilt``, ``max_tilt``] (rad). Whether the Panda reaches one is for the primitive's kinematic check."""
    tilts = rng.uniform(-max_tilt, max_tilt, size=(len(candidates), 2))
    return [
        replace(candidate, tilt=(float(about), float(across))) for candidate, (about, across) in zip(candidates, tilts)
    ]


def sample_tilted(
    scene: SceneObservation, ooi: int, rng: np.random.Generator, count: int, grasp: GraspConfig, max_tilt: float
) -> list[Candidate]:
    """``count`` candidates of :func:`sample_candidates`, then tilted (:func:`tilted_candidates`), from ``rng``."""
    return tilted_candidates(sample_candidates(scene, ooi, rng, count, grasp), rng, max_tilt)


def _extents(
    scene: SceneObservation, mask: np.ndarray, centres: np.ndarray, angles: list[float]
) -> tuple[np.ndarray, np.ndarray]:
    """For each centre (u, v) and axis angle: the mask's width (m) along the axis through it (the run of mask
    pixels either side of the centre pixel, at most the open pads' reach) and the highest point of the heights on
    that run (the centre pixel included). All candidates in one array pass."""
    pixel = scene.metres_per_pixel(scene.camera_height - scene.floor_height)
    reach = int(math.ceil(PAD_GAP_OPEN / pixel)) + 2
    steps = np.arange(-reach, reach + 1)
    directions = np.array([[math.cos(angle), math.sin(angle)] for angle in angles])
    points = centres[:, None, :] + steps[None, :, None] * directions[:, None, :]
    u = np.clip(np.round(points[..., 0]).astype(int), 0, mask.shape[1] - 1)
    v = np.clip(np.round(points[..., 1]).astype(int), 0, mask.shape[0] - 1)
    inside = mask[v, u]
    stop = np.zeros((len(inside), 1), dtype=bool)  # a sentinel: every run ends
    below = np.argmin(np.concatenate([inside[:, reach - 1 :: -1], stop], axis=1), axis=1)  # run length under reach
    above = np.argmin(np.concatenate([inside[:, reach + 1 :], stop], axis=1), axis=1)  # and over it
    low, high = reach - below, reach + above
    on_run = (steps[None, :] + reach >= low[:, None]) & (steps[None, :] + reach <= high[:, None])
    tops = np.where(on_run, scene.heights[v, u], -np.inf).max(axis=1)
    return (high - low + 1) * pixel, tops


def planned_candidates(
    scene: SceneObservation, ooi: int, planner: AntipodalGraspPlanner, rng: np.random.Generator, count: int
) -> list[Candidate]:
    """The analytic planner's grasp of ``ooi`` (if it finds one) and ``count`` perturbations of it (centre by
    ``grasp.centre_noise``, angle by ``grasp.angle_noise_deg``, as its robustness draws them): the region where
    the baseline is confident, so that both qualities are compared where either says yes."""
    plan = planner.plan(scene, ooi)
    if plan is None:
        return []
    (u1, v1), (u2, v2) = plan.contacts
    centre, angle = np.array([(u1 + u2) / 2.0, (v1 + v2) / 2.0]), math.atan2(v2 - v1, u2 - u1) % math.pi
    pad_height, top = plan.centre[2] - plan.depth, plan.centre[2]
    pixel = scene.metres_per_pixel(scene.camera_height - top)
    config = planner.config
    found = [Candidate((float(centre[0]), float(centre[1])), angle, plan.width, pad_height, top)]
    for _ in range(count):
        moved = centre + rng.normal(0.0, config.centre_noise / pixel, 2)
        turned = angle + rng.normal(0.0, math.radians(config.angle_noise_deg))
        found.append(Candidate((float(moved[0]), float(moved[1])), float(turned), plan.width, pad_height, top))
    return found


def world_grasp(scene: SceneObservation, candidate: Candidate) -> tuple[tuple[float, float, float], float]:
    """The candidate as :func:`primitives.grasp` takes it: the world point above its centre on the object's top
    (m) and the closing axis's world angle (rad)."""
    u, v = candidate.centre_uv
    depth = scene.camera_height - candidate.top
    here = scene.world_point(u, v, depth)
    there = scene.world_point(u + 10.0 * math.cos(candidate.angle), v + 10.0 * math.sin(candidate.angle), depth)
    return (float(here[0]), float(here[1]), candidate.top), math.atan2(there[1] - here[1], there[0] - here[0])

"""One observation of the bin as the policies see it: depth, masks, the known target, and image geometry.

Built from a rendered frame by :func:`observe`; policies read only this (no physics handle, no pybullet). Beside
the images it carries one question a policy may ask of the robot's own model: whether the grasp primitive would
refuse a grasp before moving (``reach``: the Panda's kinematics against the two bins, no object consulted).
The camera looks straight down, so the height of a pixel above the table is ``camera_height - depth`` and one
pixel spans ``depth / fx`` metres on a surface at that depth.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mssearch.perception.free_space import bin_bottom_mask
from mssearch.perception.masks import Perception, perceive


@dataclass
class SceneObservation:
    """Depth (m), RGB, visible masks, bin-bottom mask, and the geometry needed to map pixels to the world."""

    rgb: np.ndarray
    depth: np.ndarray
    perception: Perception
    bin_bottom: np.ndarray
    heights: np.ndarray
    fx: float
    camera_height: float
    floor_height: float
    wall_height: float
    bin_low: np.ndarray
    bin_high: np.ndarray
    deproject: object
    # reach(centre, axis_angle, width, depth, tilt) -> "ok" | "unreachable" | "bin_collision": the grasp primitive's
    # kinematic pre-check (mssearch.sim.primitives.grasp_reach) in the observed world; None where there is none.
    reach: Callable[..., str] | None = None

    @property
    def masks(self) -> dict[int, np.ndarray]:
        return self.perception.masks

    def world_point(self, u: float, v: float, depth: float | None = None) -> np.ndarray:
        """World point (m) of pixel (u, v), at its measured depth unless ``depth`` is given."""
        if depth is None:
            row = int(np.clip(round(v), 0, self.depth.shape[0] - 1))
            col = int(np.clip(round(u), 0, self.depth.shape[1] - 1))
            depth = float(self.depth[row, col])
        return np.asarray(self.deproject(u, v, depth))

    def metres_per_pixel(self, depth: float) -> float:
        return depth / self.fx

    def others_mask(self, ooi: int) -> np.ndarray:
        """Union of every visible object's mask except the OOI's."""
        union = np.zeros(self.depth.shape, dtype=bool)
        for body, mask in self.masks.items():
            if body != ooi:
                union |= mask
        return union


def observe(world: object, frame: object, min_target_pixels: int) -> SceneObservation:
    """The :class:`SceneObservation` of ``frame`` rendered from ``world`` (objects in the main bin only)."""
    from mssearch.sim.primitives import grasp_reach  # the simulation's, imported only where there is a world

    objects = world.objects_in_bin()
    perception = perceive(frame.segmentation, objects, world.target, min_target_pixels)
    camera = world.camera
    return SceneObservation(
        rgb=frame.rgb,
        depth=frame.depth,
        perception=perception,
        bin_bottom=bin_bottom_mask(world.bin_bottom_pixels(), frame.depth.shape),
        heights=camera.position[2] - frame.depth,
        fx=camera.fx,
        camera_height=float(camera.position[2]),
        floor_height=world.bin.floor_top,
        wall_height=world.bin.wall_top,
        bin_low=world.bin.inner.low,
        bin_high=world.bin.inner.high,
        deproject=camera.deproject,
        reach=functools.partial(grasp_reach, world),
    )

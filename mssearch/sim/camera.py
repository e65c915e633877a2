"""A pinhole RGB-D camera rendered by PyBullet's TinyRenderer (a RealSense D435 stand-in, paper §VI-A).

Pixel coordinates are (u, v): u to the right (columns), v down (rows). Depth is metric z-depth along the
optical axis (m). TinyRenderer's principal point is (W/2, H/2 - 1), not the textbook ((W-1)/2, (H-1)/2): with
the textbook value deprojection is off by half a pixel (docs/design.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mssearch.sim.cell import CameraPose
from mssearch.sim.client import Physics


@dataclass
class Frame:
    """One rendered view: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32 metres, ``segmentation`` (H, W)
    int32 body ids (-1 for background)."""

    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray


class Camera:
    """Intrinsics and pose from :class:`CameraPose`; renders frames and maps pixels to world points."""

    def __init__(self, config: CameraPose) -> None:
        self.config = config
        self.width, self.height = config.width, config.height
        self.fy = (self.height / 2.0) / math.tan(math.radians(config.fov_v_deg) / 2.0)
        self.fx = self.fy
        self.cx = self.width / 2.0
        self.cy = self.height / 2.0 - 1.0
        position = np.asarray(config.position, dtype=float)
        forward = np.asarray(config.target, dtype=float) - position
        forward /= np.linalg.norm(forward)
        up = np.asarray(config.up, dtype=float)
        right = np.cross(forward, up)
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        # Camera frame: x right (u), y down (v), z forward (optical axis); columns are those axes in the world.
        self.rotation = np.stack([right, down, forward], axis=1)
        self.position = position
        self._view: list[float] | None = None
        self._projection: list[float] | None = None

    @property
    def intrinsics(self) -> np.ndarray:
        """The 3x3 pinhole matrix K (pixels)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def render(self, physics: Physics) -> Frame:
        """Render RGB, metric depth and segmentation with TinyRenderer (no shadows)."""
        if self._view is None:
            config = self.config
            self._view = physics.p.computeViewMatrix(config.position, config.target, config.up)
            aspect = self.width / self.height
            self._projection = physics.p.computeProjectionMatrixFOV(config.fov_v_deg, aspect, config.near, config.far)
        _, _, rgba, depth_buffer, segmentation = physics.p.getCameraImage(
            self.width,
            self.height,
            self._view,
            self._projection,
            shadow=0,
            renderer=physics.p.ER_TINY_RENDERER,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)
        depth_buffer = np.asarray(depth_buffer, dtype=np.float64).reshape(self.height, self.width)
        near, far = self.config.near, self.config.far
        depth = (far * near / (far - (far - near) * depth_buffer)).astype(np.float32)
        segmentation = np.asarray(segmentation, dtype=np.int32).reshape(self.height, self.width)
        return Frame(rgba[..., :3].copy(), depth, segmentation)

    def deproject(self, u: np.ndarray | float, v: np.ndarray | float, depth: np.ndarray | float) -> np.ndarray:
        """World points (..., 3) in metres of pixels (u, v) with metric z-depth ``depth``."""
        u, v, depth = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float), np.asarray(depth, float))
        camera_points = np.stack([(u - self.cx) / self.fx * depth, (v - self.cy) / self.fy * depth, depth], axis=-1)
        return camera_points @ self.rotation.T + self.position

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (..., 2) as (u, v), and z-depth (...) in metres, of world points (..., 3)."""
        camera_points = (np.asarray(points, float) - self.position) @ self.rotation
        depth = camera_points[..., 2]
        u = self.fx * camera_points[..., 0] / depth + self.cx
        v = self.fy * camera_points[..., 1] / depth + self.cy
        return np.stack([u, v], axis=-1), depth

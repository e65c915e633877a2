"""The free space push policy, FSP (Danielczuk et al., "Linear push policies to increase grasp access for robot
bin picking", CASE 2018), as Mechanical Search uses it (paper §IV).

Push the OOI from behind along the line from its centre towards the freest point of the bin: the maximum of the
distance transform of the bin's free space (bin bottom minus every visible object). The closed fingers start
``behind`` metres behind the OOI's visible edge, at a height just above whatever lies under them, and travel
``distance`` metres with the hand's broad side forward, or its narrow side where the broad side would meet a
bin wall or a neighbour. The push is rejected (None, quality -1) when the fingers would start as high as the
OOI's top (on a neighbour behind it: the OOI would be missed), when the fingers' approach to the OOI would hit
another object, or when in both hand orientations the hand's descent would land on a neighbour or the hand,
lower than the bin walls, would leave the bin.

Quality: the predicted free-space gain. The OOI's mask is shifted by ``expected_shift`` metres along the push
(objects in a heap move only a few centimetres per 10 cm push) and its free space FS (paper Eq. 3, others fixed)
is recomputed: ``q = FS_after / (FS_before + FS_after)`` in [0, 1]; 0.5 means no gain, above 0.5 a gain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from mssearch.config import FspConfig
from mssearch.perception.crops import mask_centre
from mssearch.perception.free_space import free_space_of
from mssearch.perception.scene import SceneObservation
from mssearch.policies.geometry import HAND_ABOVE_TOOL, HAND_HALF_SPAN, TIP_BELOW_TOOL, hand_clear_of_bin
from mssearch.sim.gripper import PAD_WIDTH


@dataclass
class PlannedPush:
    """A push for :func:`mssearch.sim.primitives.push` (world, m, rad), its quality, and its image start/end
    pixels (u, v) for drawing."""

    start: tuple[float, float, float]
    direction: float
    yaw: float
    distance: float
    quality: float
    start_uv: tuple[float, float]
    end_uv: tuple[float, float]


class FreeSpacePushPolicy:
    """See the module docstring."""

    def __init__(self, config: FspConfig) -> None:
        self.config = config

    def plan(self, scene: SceneObservation, ooi: int) -> PlannedPush | None:
        config = self.config
        mask = scene.masks.get(ooi)
        if mask is None or not mask.any():
            return None
        others = scene.others_mask(ooi)
        free = (scene.bin_bottom & ~others & ~mask).astype(np.uint8)
        distance = cv2.distanceTransform(free, cv2.DIST_L2, 3)
        if distance.max() <= 0:
            return None
        freest_v, freest_u = np.unravel_index(int(np.argmax(distance)), distance.shape)
        centre = np.array(mask_centre(mask))
        offset = np.array([freest_u, freest_v], dtype=float) - centre
        if np.linalg.norm(offset) < 1.0:
            return None
        heading = offset / np.linalg.norm(offset)
        ooi_depth = float(np.median(scene.depth[mask]))
        pixel = scene.metres_per_pixel(ooi_depth)
        heights = scene.heights
        # Walk back from the centre until the ray leaves the OOI's mask: its visible rear edge.
        back = 0.0
        limit = max(mask.shape)
        while back < limit and _lookup(mask, centre - back * heading, False):
            back += 1.0
        start_uv = centre - (back + config.behind / pixel) * heading
        across = np.array([-heading[1], heading[0]])
        finger = np.linspace(-PAD_WIDTH / 2, PAD_WIDTH / 2, 5) / pixel
        around_start = start_uv + finger[:, None] * across
        under_fingers = max(_height(heights, point, others | ~mask) for point in around_start)
        tool_height = max(scene.floor_height + 0.025, under_fingers + config.clearance + TIP_BELOW_TOOL)
        ooi_top = float(heights[mask].max())
        if tool_height - TIP_BELOW_TOOL > ooi_top - config.clearance:
            return None
        travel = config.distance / pixel
        # The descent and the approach up to the OOI's rear edge must touch nothing: past that edge the fingers
        # follow the OOI, and whatever lies ahead is pushed by the OOI, which is what a push in clutter does.
        approach = np.arange(0.0, config.behind / pixel + 1.0, 1.0)
        swept = start_uv + approach[:, None, None] * heading + finger[None, :, None] * across
        if _max_height(heights, swept.reshape(-1, 2), others) > tool_height - TIP_BELOW_TOOL - config.clearance:
            return None
        floor_depth = scene.camera_height - scene.floor_height
        start_world = scene.world_point(start_uv[0], start_uv[1], floor_depth)
        end_uv = start_uv + travel * heading
        end_world = scene.world_point(end_uv[0], end_uv[1], floor_depth)
        direction = math.atan2(end_world[1] - start_world[1], end_world[0] - start_world[0])
        # The hand's broad side first (closing axis across the push); where that meets a wall or a neighbour,
        # the narrow side (closing axis along the push: the hand body then reaches over the OOI).
        hand_bottom = tool_height + HAND_ABOVE_TOOL
        span = np.linspace(-HAND_HALF_SPAN, HAND_HALF_SPAN, 21) / pixel
        yaw = None
        for side, candidate in ((across, direction + math.pi / 2), (heading, direction)):
            hand = start_uv + span[:, None] * side
            if _max_height(heights, hand, others) > hand_bottom - config.clearance:
                continue
            if hand_clear_of_bin(scene, (start_world, end_world), candidate, tool_height, config.clearance):
                yaw = candidate
                break
        if yaw is None:
            return None
        quality = self._quality(scene, mask, others, heading * config.expected_shift / pixel)
        return PlannedPush(
            start=(float(start_world[0]), float(start_world[1]), float(tool_height)),
            direction=direction,
            yaw=yaw,
            distance=config.distance,
            quality=quality,
            start_uv=(float(start_uv[0]), float(start_uv[1])),
            end_uv=(float(end_uv[0]), float(end_uv[1])),
        )

    @staticmethod
    def _quality(scene: SceneObservation, mask: np.ndarray, others: np.ndarray, shift: np.ndarray) -> float:
        before = free_space_of(mask, others, scene.bin_bottom)
        moved = cv2.warpAffine(
            mask.astype(np.uint8), np.float32([[1, 0, shift[0]], [0, 1, shift[1]]]), (mask.shape[1], mask.shape[0])
        ).astype(bool)
        after = free_space_of(moved, others, scene.bin_bottom)
        return float(after / (before + after)) if before + after > 0 else 0.0


def _lookup(image: np.ndarray, point: np.ndarray, outside: bool) -> bool:
    col, row = int(round(point[0])), int(round(point[1]))
    if 0 <= row < image.shape[0] and 0 <= col < image.shape[1]:
        return bool(image[row, col])
    return outside


def _height(heights: np.ndarray, point: np.ndarray, counted: np.ndarray) -> float:
    """Height (m) at ``point`` where ``counted`` (else -inf); outside the image counts as a wall (+inf)."""
    col, row = int(round(point[0])), int(round(point[1]))
    if not (0 <= row < heights.shape[0] and 0 <= col < heights.shape[1]):
        return math.inf
    return float(heights[row, col]) if counted[row, col] else -math.inf


def _max_height(heights: np.ndarray, points: np.ndarray, counted: np.ndarray) -> float:
    """Highest ``counted`` pixel among ``points`` (u, v); a point outside the image is +inf."""
    cols = np.rint(points[:, 0]).astype(np.intp)
    rows = np.rint(points[:, 1]).astype(np.intp)
    valid = (rows >= 0) & (rows < heights.shape[0]) & (cols >= 0) & (cols < heights.shape[1])
    if not valid.all():
        return math.inf
    values = np.where(counted[rows, cols], heights[rows, cols], -np.inf)
    return float(values.max()) if values.size else -math.inf

"""What the learned policies observe and how their actions become pushes: the builders shared by inference
(``policies/learned/``) and training (``rl/``), so that a policy meets at inference the observation and the action
geometry it was trained with.

Push observation (paper §IV-A): the 40x40 crop of the height map centred on the OOI, heights above the bin floor
/ ``HEIGHT_SCALE``, clipped to [0, 1]; in :func:`push_observation` everything outside the bin's floor reads 1.
Push action (x_rel, y_rel, sin a, cos a, sin phi, cos phi) in [-1, 1]^6: the push start relative to the crop, the
push direction a and the gripper yaw phi, both image-plane angles (u right, v down), converted to world angles
through the camera. ASP observation (paper §V-A): the OOI's height and mask crops and the scalars
(x_rel, y_rel, q_grasp, q_push, is_target).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import cv2
import numpy as np

from mssearch.perception.crops import (
    OBSERVATION_SIZE,
    crop,
    crop_pixel,
    crop_size_for,
    mask_centre,
    mask_observation,
    relative_coordinates,
)
from mssearch.perception.scene import SceneObservation
from mssearch.policies.geometry import TIP_BELOW_TOOL, hand_clear_of_bin

HEIGHT_SCALE = 0.3  # metres of height above the bin floor that map to 1 in every learned policy's crops
# What the push env observes; exported with a trained policy, so the plug-in feeds it what it was trained on.
OBSERVATION = "heights+walls"
SCALARS = 5  # the ASP's scalars: x_rel, y_rel, q_grasp, q_push, is_target
SCALAR_Q_GRASP, SCALAR_IS_TARGET = 2, 4
# Scales of the wall projection's Gaussian perturbations of a push action, smallest first.
PROJECTION_SCALES = (0.05, 0.1, 0.2, 0.4, 0.8, 1.6)


def decode_action(action: np.ndarray) -> tuple[float, float, float, float]:
    """(x_rel, y_rel, image push angle, image yaw angle) of a raw action in [-1, 1]^6."""
    action = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    return float(action[0]), float(action[1]), math.atan2(action[2], action[3]), math.atan2(action[4], action[5])


def height_crop(scene: SceneObservation, centre: tuple[float, float], scale: float = HEIGHT_SCALE) -> np.ndarray:
    """The (1, 40, 40) observation: heights above the bin floor around ``centre``, scaled and clipped."""
    return _resized(_height_window(scene, centre, scale))


def push_observation(scene: SceneObservation, centre: tuple[float, float], scale: float = HEIGHT_SCALE) -> np.ndarray:
    """The push env's (1, 40, 40) observation: :func:`height_crop` with every pixel outside the bin's floor (the
    walls' slopes, the table, beyond the image) at 1, the top of the scale.

    Why: the walls decide whether a push can be executed (most uniform pushes meet one), but in the plain height
    crop a wall is a rim one cell wide with the table beyond it at 0, the value of empty floor; here the walls are
    obstacles the full height of the scale. (Policies trained before this observe ``height_crop``; the exported
    weights say which: ``OBSERVATIONS``.)
    """
    window = _height_window(scene, centre, scale)
    window[~crop(scene.bin_bottom, centre, window.shape[0], False)] = 1.0
    return _resized(window)


def _height_window(scene: SceneObservation, centre: tuple[float, float], scale: float) -> np.ndarray:
    """The full-resolution crop window of scaled heights (crop first: scaling the window is cheap)."""
    window = crop(scene.heights, centre, crop_size_for(scene.depth.shape[1]), scene.floor_height)
    return np.clip((window - scene.floor_height) / scale, 0.0, 1.0).astype(np.float32)


def _resized(window: np.ndarray) -> np.ndarray:
    """A crop window resized to the (1, 40, 40) observation (area averaging)."""
    small = cv2.resize(window, (OBSERVATION_SIZE, OBSERVATION_SIZE), interpolation=cv2.INTER_AREA)
    return small[None].astype(np.float32)


# Observation functions by the name a trained policy's export gives (exports without one observe "heights").
OBSERVATIONS = {"heights": height_crop, OBSERVATION: push_observation}


def projection_offsets(per_scale: int = 4, seed: int = 0) -> np.ndarray:
    """A fixed set of the projection's perturbations, (len(SCALES) * per_scale, 6), smallest scale first: what the
    plug-in uses, so that the same observation gives the same push."""
    rng = np.random.default_rng(seed)
    return np.concatenate([scale * rng.standard_normal((per_scale, 6)) for scale in PROJECTION_SCALES])


def project_action(
    action: np.ndarray, clear: Callable[[np.ndarray], bool], offsets: Iterable[np.ndarray]
) -> np.ndarray | None:
    """``action`` when ``clear(action)``, else the first ``action + offset`` (clipped to [-1, 1]) that is clear,
    else None."""
    action = np.clip(action, -1.0, 1.0).astype(np.float32)
    if clear(action):
        return action
    for offset in offsets:
        candidate = np.clip(action + offset, -1.0, 1.0).astype(np.float32)
        if clear(candidate):
            return candidate
    return None


def push_from_action(
    scene: SceneObservation, centre: tuple[float, float], action: np.ndarray, transit_height: float
) -> tuple[np.ndarray, float, float]:
    """World push start (m), direction and yaw (rad) of ``action`` for the OOI crop centred on ``centre``."""
    x_rel, y_rel, push_angle, yaw_angle = decode_action(action)
    u, v = crop_pixel((x_rel, y_rel), centre, crop_size_for(scene.depth.shape[1]))
    rows, cols = scene.heights.shape
    inside = 0 <= round(v) < rows and 0 <= round(u) < cols
    surface = float(scene.heights[int(round(v)), int(round(u))]) if inside else scene.floor_height
    tool = min(max(scene.floor_height + 0.025, surface + TIP_BELOW_TOOL + 0.003), transit_height - 0.05)
    depth = scene.camera_height - tool
    start = scene.world_point(u, v, depth)
    direction = _world_angle(scene, start, u, v, depth, push_angle)
    yaw = _world_angle(scene, start, u, v, depth, yaw_angle)
    start[2] = tool
    return start, direction, yaw


def clear_push_from_action(
    scene: SceneObservation, centre: tuple[float, float], action: np.ndarray, transit_height: float, distance: float
) -> tuple[np.ndarray, float, float] | None:
    """:func:`push_from_action`, or None when its ``distance`` m push would take the hand or the fingers through
    a bin wall (``hand_clear_of_bin``)."""
    start, direction, yaw = push_from_action(scene, centre, action, transit_height)
    end = start[:2] + distance * np.array([math.cos(direction), math.sin(direction)])
    return (start, direction, yaw) if hand_clear_of_bin(scene, (start[:2], end), yaw, float(start[2])) else None


def push_pixels(
    scene: SceneObservation, centre: tuple[float, float], action: np.ndarray, tool_height: float, distance: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Image pixels (u, v) where ``action``'s push starts and ends (for drawing): at the tool's depth a pinhole
    camera maps image lengths to world lengths linearly, so the end is ``distance`` / (m per pixel) along the
    push's image angle; no deprojection round trip."""
    x_rel, y_rel, push_angle, _ = decode_action(action)
    u, v = crop_pixel((x_rel, y_rel), centre, crop_size_for(scene.depth.shape[1]))
    travel = distance / scene.metres_per_pixel(scene.camera_height - tool_height)
    return (float(u), float(v)), (float(u + travel * math.cos(push_angle)), float(v + travel * math.sin(push_angle)))


def _world_angle(
    scene: SceneObservation, here: np.ndarray, u: float, v: float, depth: float, image_angle: float
) -> float:
    """World angle (rad) of the image-plane direction ``image_angle`` at pixel (u, v), world point ``here``."""
    there = scene.world_point(u + 10.0 * math.cos(image_angle), v + 10.0 * math.sin(image_angle), depth)
    return math.atan2(there[1] - here[1], there[0] - here[0])


def asp_observation(
    scene: SceneObservation, ooi: int, q_grasp: float, q_push: float, height_scale: float = HEIGHT_SCALE
) -> dict:
    """The observation of paper §V-A for object ``ooi``: height and mask crops, (x_rel, y_rel, q_grasp, q_push),
    and whether perception identified ``ooi`` as the target (``rl/asp/env.py`` says why)."""
    mask = scene.masks[ooi]
    centre = mask_centre(mask)
    heights = height_crop(scene, centre, height_scale)[0]
    mask_crop = mask_observation(mask, centre, crop_size_for(scene.depth.shape[1]))
    x_rel, y_rel = relative_coordinates(centre, scene.depth.shape[1], scene.depth.shape[0])
    return {
        "image": np.stack([heights, mask_crop]).astype(np.float32),
        "scalars": np.array([x_rel, y_rel, q_grasp, q_push, float(ooi == scene.perception.target)], np.float32),
    }


GRASP_CROP = 32  # px a side of a grasp's crop
GRASP_CROP_METRES = 0.128  # what the crop spans: the open hand (77.8 mm) and its fingers, with room beside them
GRASP_DEPTH_SCALE = 0.1  # m of height above or below the pads' centre that map to +-1


def grasp_crop(
    scene: SceneObservation, mask: np.ndarray, centre_uv: tuple[float, float], angle: float, pad_height: float
) -> np.ndarray:
    """The (2, 32, 32) input of a grasp-quality network (Dex-Net 2.0's GQ-CNN style): the height map around the
    grasp centre (u, v), rotated so that the closing axis (image angle ``angle``, rad) runs along the crop's rows,
    at a fixed metric scale (``GRASP_CROP_METRES`` across, whatever the depth), as heights relative to the pads'
    centre (``pad_height``, m; / ``GRASP_DEPTH_SCALE``, clipped to [-1, 1]); and the OOI's ``mask`` the same way
    (channel 1). A crop of a grasp rotated by 180° about its centre is the crop flipped both ways."""
    return grasp_crops(scene, mask, [(centre_uv, angle, pad_height)])[0]


def grasp_crops(
    scene: SceneObservation, mask: np.ndarray, grasps: list[tuple[tuple[float, float], float, float]]
) -> np.ndarray:
    """:func:`grasp_crop` of each (centre (u, v), angle, pad height) of one object: (N, 2, 32, 32)."""
    heights = np.asarray(scene.heights, dtype=np.float32)
    occupancy = mask.astype(np.float32)
    size = (GRASP_CROP, GRASP_CROP)
    crops = np.empty((len(grasps), 2, GRASP_CROP, GRASP_CROP), np.float32)
    for index, (centre_uv, angle, pad_height) in enumerate(grasps):
        metres = scene.metres_per_pixel(scene.camera_height - pad_height)
        scale = GRASP_CROP * metres / GRASP_CROP_METRES  # output px per image px
        rotation = cv2.getRotationMatrix2D((float(centre_uv[0]), float(centre_uv[1])), math.degrees(angle), scale)
        rotation[:, 2] += (GRASP_CROP - 1) / 2.0 - np.asarray(centre_uv, dtype=float)
        around = cv2.warpAffine(heights, rotation, size, flags=cv2.INTER_LINEAR, borderValue=float(scene.floor_height))
        crops[index, 0] = np.clip((around - pad_height) / GRASP_DEPTH_SCALE, -1.0, 1.0)
        crops[index, 1] = cv2.warpAffine(occupancy, rotation, size, flags=cv2.INTER_LINEAR, borderValue=0.0)
    return crops

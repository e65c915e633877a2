"""The free-space metric and the push reward (paper §IV-A, Eq. 1-4).

For object O_i, the bin-free-space mask is the bin-bottom mask minus every *other* object's visible mask
(Eq. 4; O_i's own pixels count as free). Its distance transform DT (OpenCV, L2, in pixels) gives at each free
pixel the distance to the nearest obstacle: another object or the bin bottom's edge. FS_i (Eq. 3) is DT summed
over O_i's mask and divided by O_i's area: the mean distance (px) from O_i's pixels to the nearest obstacle. The
reward (Eq. 1) weighs the OOI's change in free space ten times the mean change of the others.

Units: pixels of the image the masks come from (multiply by metres per pixel at the bin floor for metres).
"""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np


def bin_bottom_mask(corners_uv: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Boolean mask of the bin floor: the polygon of its corners' pixels (u, v), in an image of ``shape``."""
    mask = np.zeros(shape, dtype=np.uint8)
    cv2.fillPoly(mask, [np.round(np.asarray(corners_uv)).astype(np.int32)], 1)
    return mask.astype(bool)


def free_space_of(object_mask: np.ndarray, others_mask: np.ndarray, bin_bottom: np.ndarray) -> float:
    """FS_i (Eq. 3): mean over ``object_mask`` of the distance transform of bin bottom minus ``others_mask``.

    Returns 0.0 for an object with no visible pixels.
    """
    area = int(object_mask.sum())
    if area == 0:
        return 0.0
    free = (bin_bottom & ~others_mask).astype(np.uint8)
    distance = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return float(distance[object_mask].sum() / area)


def free_space(masks: Mapping[int, np.ndarray], bin_bottom: np.ndarray) -> dict[int, float]:
    """FS_i for every object of ``masks`` (object id -> boolean visible mask)."""
    union = np.zeros(bin_bottom.shape, dtype=np.int32)
    for mask in masks.values():
        union += mask
    return {body: free_space_of(mask, (union - mask) > 0, bin_bottom) for body, mask in masks.items()}


def push_reward(before: Mapping[int, float], after: Mapping[int, float], ooi: int, ooi_weight: float = 10.0) -> float:
    """r_t (Eq. 1): (10 * dFS_OOI + mean over the other objects of dFS_i) / 11, over objects seen in both.

    With no other object the mean term is 0.
    """
    others = [body for body in before if body != ooi and body in after]
    mean_others = sum(after[b] - before[b] for b in others) / len(others) if others else 0.0
    return float((ooi_weight * (after[ooi] - before[ooi]) + mean_others) / (ooi_weight + 1.0))

"""Observation crops around the object of interest (paper §IV-A, §V-A).

A square crop of 220 x 220 px of a 640 x 480 image (scaled with the image width for other resolutions), centred on
the OOI, resized to 40 x 40. Pixels of the crop outside the image are padded with a fill value; the crop is never
shifted to stay inside the image, so the OOI always sits at the crop's centre. Pixel coordinates are (u, v) =
(column, row).
"""

from __future__ import annotations

import cv2
import numpy as np

PAPER_CROP = 220
PAPER_WIDTH = 640
OBSERVATION_SIZE = 40


def crop_size_for(image_width: int) -> int:
    """The crop side (px) that covers what 220 px cover at 640 px wide (paper §V-A)."""
    return max(2, int(round(PAPER_CROP * image_width / PAPER_WIDTH)))


def mask_centre(mask: np.ndarray) -> tuple[float, float]:
    """Centroid (u, v) of a boolean mask's pixels; raises ValueError for an empty mask.

    The pixels are gathered inside the mask's bounding box (found with row/column ``any``): for one object's mask
    about ten times faster than ``np.nonzero`` or ``cv2.moments`` over the whole image (docs/design.md).
    """
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        raise ValueError("empty mask has no centre")
    cols = np.flatnonzero(mask.any(axis=0))
    sub_rows, sub_cols = np.nonzero(mask[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1])
    return float(sub_cols.mean() + cols[0]), float(sub_rows.mean() + rows[0])


def crop_window(centre: tuple[float, float], size: int) -> tuple[int, int]:
    """Top-left (u0, v0) of the ``size`` x ``size`` window centred on ``centre`` (u, v)."""
    return int(round(centre[0])) - size // 2, int(round(centre[1])) - size // 2


def crop(image: np.ndarray, centre: tuple[float, float], size: int, fill: float) -> np.ndarray:
    """The ``size`` x ``size`` window of ``image`` centred on ``centre`` (u, v); outside pixels = ``fill``."""
    height, width = image.shape[:2]
    u0, v0 = crop_window(centre, size)
    out = np.full((size, size, *image.shape[2:]), fill, dtype=image.dtype)
    top, left = max(0, v0), max(0, u0)
    bottom, right = min(height, v0 + size), min(width, u0 + size)
    if top < bottom and left < right:
        out[top - v0 : bottom - v0, left - u0 : right - u0] = image[top:bottom, left:right]
    return out


def depth_observation(
    depth: np.ndarray, centre: tuple[float, float], size: int, fill: float, out: int = OBSERVATION_SIZE
) -> np.ndarray:
    """The depth crop (m) around ``centre`` resized to ``out`` x ``out`` (area averaging), float32."""
    window = crop(depth.astype(np.float32), centre, size, fill)
    return cv2.resize(window, (out, out), interpolation=cv2.INTER_AREA)


def mask_observation(
    mask: np.ndarray, centre: tuple[float, float], size: int, out: int = OBSERVATION_SIZE
) -> np.ndarray:
    """The OOI mask cropped like the depth and resized to ``out`` x ``out``: the covered share per cell, [0, 1]."""
    window = crop(mask.astype(np.float32), centre, size, 0.0)
    return cv2.resize(window, (out, out), interpolation=cv2.INTER_AREA)


def relative_coordinates(centre: tuple[float, float], width: int, height: int) -> tuple[float, float]:
    """(x_rel, y_rel) in [-1, 1] of pixel ``centre`` (u, v): -1 at the left/top edge, +1 at the right/bottom."""
    x_rel = 2.0 * centre[0] / max(1, width - 1) - 1.0
    y_rel = 2.0 * centre[1] / max(1, height - 1) - 1.0
    return float(np.clip(x_rel, -1.0, 1.0)), float(np.clip(y_rel, -1.0, 1.0))


def crop_pixel(relative: tuple[float, float], centre: tuple[float, float], size: int) -> tuple[float, float]:
    """Image pixel (u, v) of a point given relative to a crop, (x_rel, y_rel) in [-1, 1] (paper §IV-A action)."""
    u0, v0 = crop_window(centre, size)
    return u0 + (relative[0] + 1.0) / 2.0 * (size - 1), v0 + (relative[1] + 1.0) / 2.0 * (size - 1)

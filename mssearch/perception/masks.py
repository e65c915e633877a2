"""Visible masks and the target's identification from a rendered frame (stand-ins, see the package doc)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Perception:
    """What the policy may know of a frame: visible masks of the objects in the bin, and the target's id when
    at least ``min_target_pixels`` of it are visible (else None: a hidden target is not known)."""

    masks: dict[int, np.ndarray]
    areas: dict[int, int]
    target: int | None


def perceive(segmentation: np.ndarray, objects: list[int], target: int, min_target_pixels: int) -> Perception:
    """Visible masks of ``objects`` (body ids) from ``segmentation``; objects with no visible pixel are left out."""
    masks, areas = {}, {}
    for body in objects:
        mask = segmentation == body
        area = int(mask.sum())
        if area:
            masks[body], areas[body] = mask, area
    known = target if areas.get(target, 0) >= min_target_pixels else None
    return Perception(masks, areas, known)


def box_and_pixels(mask: np.ndarray) -> tuple[tuple[int, int, int, int], np.ndarray, np.ndarray]:
    """A non-empty mask's bounding box (top, bottom, left, right; bottom and right exclusive) and its pixels' rows
    and columns: those of ``np.nonzero(mask)``, in the same row-major order, found in the box at a fraction of the
    cost on a whole image."""
    occupied_rows, occupied_cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    top, bottom = int(occupied_rows[0]), int(occupied_rows[-1]) + 1
    left, right = int(occupied_cols[0]), int(occupied_cols[-1]) + 1
    rows, cols = np.nonzero(mask[top:bottom, left:right])
    return (top, bottom, left, right), rows + top, cols + left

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

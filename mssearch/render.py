"""``mssearch render``: build and settle the heap of a seed and write what the camera sees."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import cv2
import numpy as np

from mssearch.io import atomic_write_text, output_dir
from mssearch.sim.camera import Frame
from mssearch.sim.factory import make_world
from mssearch.spec import Experiment

log = logging.getLogger(__name__)


def colour_depth(depth: np.ndarray) -> np.ndarray:
    """A BGR image of metric depth (near = warm), scaled to the image's own range."""
    low, high = float(np.min(depth)), float(np.max(depth))
    scaled = np.clip((depth - low) / max(high - low, 1e-6), 0.0, 1.0)
    return cv2.applyColorMap(((1.0 - scaled) * 255).astype(np.uint8), cv2.COLORMAP_TURBO)


def colour_segmentation(segmentation: np.ndarray) -> np.ndarray:
    """A BGR image with one fixed colour per body id (background black)."""
    palette = np.random.default_rng(7).integers(40, 256, size=(int(segmentation.max()) + 2, 3), dtype=np.uint8)
    palette[0] = 0
    return palette[segmentation + 1]


def write_frame(frame: Frame, folder: Path) -> dict[str, str]:
    """Write ``rgb.png``, ``depth.png`` (colour-mapped), ``depth.npy`` (metres) and ``segmentation.png``."""
    files = {
        "rgb": folder / "rgb.png",
        "depth": folder / "depth.png",
        "depth_m": folder / "depth.npy",
        "segmentation": folder / "segmentation.png",
    }
    cv2.imwrite(str(files["rgb"]), frame.rgb[..., ::-1])
    cv2.imwrite(str(files["depth"]), colour_depth(frame.depth))
    np.save(files["depth_m"], frame.depth)
    cv2.imwrite(str(files["segmentation"]), colour_segmentation(frame.segmentation))
    return {key: path.name for key, path in files.items()}


def render(spec: Experiment) -> Path:
    """Build the heap ``seed``/``heap``, write the images and ``scene.json`` into the run dir; return it."""
    folder = output_dir()
    world = make_world(spec.world)
    try:
        trial = world.new_trial(spec.seed, spec.heap)
        frame = world.render()
        files = write_frame(frame, folder)
        areas = world.visible_areas(frame)
        scene = {
            **trial.to_dict(),
            "visible_pixels": {world.objects[body]: area for body, area in areas.items()},
            "camera": {
                "intrinsics": world.camera.intrinsics.tolist(),
                "width": world.camera.width,
                "height": world.camera.height,
            },
            "files": files,
        }
        atomic_write_text(folder / "scene.json", json.dumps(scene, indent=2))
        log.info(
            "target %s; %d objects, %d outside the bin; settled in %d steps; wrote %s",
            trial.target_name,
            len(trial.objects),
            len(trial.outside_bin),
            trial.settle_steps,
            folder,
        )
        if spec.world.cell.gui:
            log.info("The PyBullet window shows the scene; close it to exit.")
            while world.physics.p.isConnected():
                time.sleep(0.1)
    finally:
        world.close()
    return folder

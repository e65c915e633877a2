"""What happened, as pictures: per decision the camera view with the OOI outlined, the planned grasp axis or
push arrow drawn, and the decision with both qualities written on it; an MP4 (one frame per decision, via
imageio's ffmpeg) and a contact-sheet PNG per recorded episode."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np

from mssearch.eval.rollout import Step

COLOURS = {"grasp": (60, 220, 60), "push": (40, 160, 255), "skip": (160, 160, 160)}
THUMB_WIDTH = 320


def draw_step(step: Step, index: int) -> np.ndarray:
    """An RGB picture of ``step``."""
    image = np.ascontiguousarray(step.frame.rgb[..., ::-1])  # to BGR for OpenCV
    decision = step.decision
    colour = COLOURS[decision.action]
    mask = step.scene.masks.get(decision.ooi)
    if mask is not None:
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(image, contours, -1, (0, 255, 255), 2)
    scale = image.shape[1] / 640.0
    if decision.grasp is not None:
        first, second = decision.grasp.contacts
        cv2.line(image, _point(first), _point(second), COLOURS["grasp"], max(1, int(3 * scale)))
        for contact in (first, second):
            cv2.circle(image, _point(contact), max(2, int(5 * scale)), COLOURS["grasp"], -1)
    if decision.push is not None:
        cv2.arrowedLine(
            image,
            _point(decision.push.start_uv),
            _point(decision.push.end_uv),
            COLOURS["push"],
            max(1, int(3 * scale)),
            tipLength=0.2,
        )
    status = "" if decision.action == "skip" or step.executed else " (refused)"
    lines = [
        f"#{index} {decision.action}{status}",
        f"q_grasp {_quality(decision.q_grasp)}  q_push {_quality(decision.q_push)}",
    ]
    for row, text in enumerate(lines):
        origin = (8, int((24 + 24 * row) * scale) + 4)
        cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(image, text, origin, cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, colour, 1, cv2.LINE_AA)
    return image[..., ::-1]


def _point(uv: tuple[float, float]) -> tuple[int, int]:
    return int(round(uv[0])), int(round(uv[1]))


def _quality(value: float) -> str:
    return "-1 (none)" if value < 0 else f"{value:.2f}"


def write_episode(steps: list[Step], folder: Path, seed: int, fps: float = 2.0) -> tuple[Path, Path]:
    """``episode_<seed>.mp4`` (one frame per decision) and ``episode_<seed>.png`` (contact sheet)."""
    folder.mkdir(parents=True, exist_ok=True)
    pictures = [draw_step(step, index + 1) for index, step in enumerate(steps)]
    video = folder / f"episode_{seed}.mp4"
    with imageio.get_writer(video, fps=fps, codec="libx264", macro_block_size=1, quality=7) as writer:
        for picture in pictures:
            writer.append_data(picture)
    sheet = folder / f"episode_{seed}.png"
    cv2.imwrite(str(sheet), contact_sheet(pictures)[..., ::-1])
    return video, sheet


def contact_sheet(pictures: list[np.ndarray], columns: int = 4) -> np.ndarray:
    """The pictures as thumbnails on a grid (RGB)."""
    if not pictures:
        return np.zeros((10, 10, 3), dtype=np.uint8)
    height = int(round(pictures[0].shape[0] * THUMB_WIDTH / pictures[0].shape[1]))
    thumbs = [cv2.resize(picture, (THUMB_WIDTH, height), interpolation=cv2.INTER_AREA) for picture in pictures]
    rows = math.ceil(len(thumbs) / columns)
    sheet = np.full((rows * height, min(columns, len(thumbs)) * THUMB_WIDTH, 3), 255, dtype=np.uint8)
    for index, thumb in enumerate(thumbs):
        row, column = divmod(index, columns)
        sheet[row * height : (row + 1) * height, column * THUMB_WIDTH : (column + 1) * THUMB_WIDTH] = thumb
    return sheet

"""The learned grasp policy as a plug-in of the hierarchy (``setup.grasp=learned``): the grasp-quality network of
``mssearch train grasp`` scores sampled candidates and the best one is the grasp.

For the OOI, ``samples`` candidates are drawn on its mask (``grasp_candidates.sample_candidates``, the sampler the
training data used; a fixed seed, so the same scene gives the same candidates), cropped
(``observations.grasp_crop``) and scored in one batch; the candidate of the highest predicted P(lift) is returned,
its quality that probability. With ``planned`` > 0 the analytic planner's own grasp of the OOI and ``planned`` - 1
perturbations of it (``grasp_candidates.planned_candidates``, as in the training data) are scored beside them: the
network then also chooses between the planner's answer and its own samples. Like the other learned plug-ins the
network runs in float64 and its logits are rounded to a grid before the argmax (ties: the first), so the same
observation gives the same grasp anywhere.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from mssearch.config import ConfigError, GraspConfig
from mssearch.perception.scene import SceneObservation
from mssearch.policies.grasp import AntipodalGraspPlanner, PlannedGrasp
from mssearch.policies.learned.checkpoints import GRASP_KIND, load_file, load_network
from mssearch.policies.learned.grasp_candidates import Candidate, planned_candidates, sample_candidates, world_grasp
from mssearch.policies.learned.networks import GraspQualityNetwork
from mssearch.policies.learned.numerics import ASP_VALUE_GRID, NETWORK_DTYPE, logistic_quality, on_grid
from mssearch.policies.learned.observations import grasp_crops


def load_grasp_policy(path: str | Path) -> dict:
    """The exported network; a missing, corrupt or wrong-kind file is a one-line ConfigError naming it."""
    return load_file(
        path, "learned_grasp.checkpoint", GRASP_KIND, "a grasp_policy.pt written by 'mssearch train grasp'"
    )


class LearnedGraspPolicy:
    """See the module docstring."""

    def __init__(self, path: str | Path, grasp: GraspConfig, samples: int, planned: int = 0) -> None:
        payload = load_grasp_policy(path)
        self.network = GraspQualityNetwork()
        load_network(self.network, payload.get("network"), "learned_grasp.checkpoint", path, "the grasp network")
        if samples < 1:
            raise ConfigError(f"learned_grasp.samples={samples} must be at least 1 (candidates scored per object)")
        if planned < 0:
            raise ConfigError(f"learned_grasp.planned={planned} must be 0 or more (the analytic planner's candidates)")
        self.grasp, self.samples, self.meta = grasp, int(samples), payload.get("meta", {})
        self.planned = int(planned)
        self.planner = AntipodalGraspPlanner(grasp) if planned else None

    @torch.no_grad()
    def scores(self, crops: np.ndarray, grasps: np.ndarray) -> np.ndarray:
        """The logits of P(lift) for crops (N, 2, 32, 32) and (opening, depth) (N, 2), on their grid."""
        logits = self.network(torch.from_numpy(crops).to(NETWORK_DTYPE), torch.from_numpy(grasps).to(NETWORK_DTYPE))
        return on_grid(logits.numpy(), ASP_VALUE_GRID)

    def score(self, scene: SceneObservation, ooi: int, candidates: list[Candidate]) -> np.ndarray:
        """The logits of P(lift) of ``candidates`` on object ``ooi``, in one batch, on their grid."""
        crops = grasp_crops(scene, scene.masks[ooi], [(c.centre_uv, c.angle, c.pad_height) for c in candidates])
        grasps = np.array([[c.opening, c.top - c.pad_height] for c in candidates], np.float32)
        return self.scores(crops, grasps)

    def plan(self, scene: SceneObservation, ooi: int) -> PlannedGrasp | None:
        rng = np.random.default_rng(self.grasp.seed)
        candidates = sample_candidates(scene, ooi, rng, self.samples, self.grasp)
        if candidates and self.planner is not None:
            candidates += planned_candidates(scene, ooi, self.planner, rng, self.planned - 1)[: self.planned]
        if not candidates:
            return None
        scores = self.score(scene, ooi, candidates)
        best = int(np.argmax(scores))
        chosen = candidates[best]
        centre, axis = world_grasp(scene, chosen)
        half = chosen.opening / 2.0 / scene.metres_per_pixel(scene.camera_height - chosen.top)
        offset = half * np.array([math.cos(chosen.angle), math.sin(chosen.angle)])
        u, v = chosen.centre_uv
        return PlannedGrasp(
            centre=centre,
            axis_angle=axis,
            width=chosen.opening,
            depth=chosen.top - chosen.pad_height,
            quality=logistic_quality(scores[best]),
            contacts=((float(u - offset[0]), float(v - offset[1])), (float(u + offset[0]), float(v + offset[1]))),
        )

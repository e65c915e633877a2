"""The learned grasp policy as a plug-in of the hierarchy (``grasp=learned``): the grasp-quality network of
``mssearch train grasp`` scores sampled candidates and the best one is the grasp.

For the OOI, ``samples`` candidates are drawn on its mask (``grasp_candidates.sample_candidates``, the sampler the
training data used; a fixed seed, so the same scene gives the same candidates), cropped
(``observations.grasp_crop``) and scored in one batch; the candidate of the highest predicted P(lift) is returned,
its quality that probability. With ``planned`` > 0 the analytic planner's own grasp of the OOI and ``planned`` - 1
perturbations of it (``grasp_candidates.planned_candidates``, as in the training data) are scored beside them: the
network then also chooses between the planner's answer and its own samples. Like the other learned plug-ins the
network runs in float64 and its logits are rounded to a grid before the argmax (ties: the first), so the same
observation gives the same grasp anywhere.

Speed without another answer: a float32 copy of the network scores every candidate first (about four times
cheaper on a CPU), and only those within ``SCREEN_MARGIN`` of its best are scored again in float64. float32 and
float64 logits differ by ~1e-5, far inside the margin, so every candidate that can tie the float64 best is among
them and the pick (ties: the first) and its quality are those of scoring all of them in float64 (a test).

Executable grasps (``reach`` > 0): the candidates are asked, best-scored first, whether the grasp primitive would
execute them (``SceneObservation.reach``: the Panda's kinematics against the bins, the check the primitive makes
before it moves), and the first that passes is the grasp. Without it the argmax may be a grasp the primitive
refuses: on validation heaps of 20 in setup 2, where the learned push leaves the target against a wall, 31 of 52
plans on the target were refused (``bin_collision``), 14 of them on decisions where a sampled grasp lifted it.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils import mkldnn as mkldnn_utils

from mssearch.config import ConfigError, GraspConfig
from mssearch.perception.scene import SceneObservation
from mssearch.policies.grasp import AntipodalGraspPlanner, PlannedGrasp
from mssearch.policies.learned.checkpoints import GRASP_KIND, load_file, load_network
from mssearch.policies.learned.grasp_candidates import (
    Candidate,
    planned_candidates,
    sample_candidates,
    sample_tilted,
    world_grasp,
)
from mssearch.policies.learned.networks import GraspQualityNetwork, MaxPool2x2, grasp_network_for
from mssearch.policies.learned.numerics import ASP_VALUE_GRID, NETWORK_DTYPE, logistic_quality, on_grid
from mssearch.policies.learned.observations import grasp_crops

# Logit units: the float32 screen keeps the candidates this close to its best. It must exceed one grid step plus
# twice the float32 error (~1e-5); 0.5 is eight grid steps.
SCREEN_MARGIN = 0.5


class Float32Screen(nn.Module):
    """A float32 copy of a :class:`GraspQualityNetwork` for the screen, its convolutions in oneDNN's blocked
    layout with their weights reordered once (``torch.utils.mkldnn``; the dense CPU path reorders them on every
    call, which makes the 2-to-16-channel 5x5 convolution of a batch of 38 crops four times slower). Its logits
    are those of the network in float32 (~1e-6 apart). The plain float32 copy where oneDNN is not built in."""

    def __init__(self, network: GraspQualityNetwork) -> None:
        super().__init__()
        self.network = copy.deepcopy(network).float().eval()
        self.blocked = None
        if torch.backends.mkldnn.is_available():
            layers = [nn.MaxPool2d(2) if isinstance(m, MaxPool2x2) else m for m in self.network.convolutions[:-1]]
            self.blocked = mkldnn_utils.to_mkldnn(nn.Sequential(*copy.deepcopy(layers)))

    def forward(self, crop: torch.Tensor, grasp: torch.Tensor) -> torch.Tensor:
        if self.blocked is None:
            return self.network(crop, grasp)
        features = self.blocked(crop.to_mkldnn()).to_dense().flatten(1)
        return self.network.logits(features, grasp)


def load_grasp_policy(path: str | Path) -> dict:
    """The exported network; a missing, corrupt or wrong-kind file is a one-line ConfigError naming it."""
    return load_file(
        path, "learned_grasp.checkpoint", GRASP_KIND, "a grasp_policy.pt written by 'mssearch train grasp'"
    )


class LearnedGraspPolicy:
    """See the module docstring."""

    def __init__(
        self,
        path: str | Path,
        grasp: GraspConfig,
        samples: int,
        planned: int = 0,
        reach: int = 0,
    ) -> None:
        payload = load_grasp_policy(path)
        self.network = grasp_network_for(payload.get("network"))
        load_network(self.network, payload.get("network"), "learned_grasp.checkpoint", path, "the grasp network")
        # A network that takes the approach (the tilt among its inputs) also scores tilted candidates: as many, and
        # as far tilted, as its export says (mssearch train grasp with grasp_train.approach=true).
        self.approach = self.network.grasp_inputs == 4
        tilted = payload.get("meta", {}).get("tilted", {}) if self.approach else {}
        self.tilted, self.max_tilt = int(tilted.get("samples", 0)), math.radians(float(tilted.get("max_deg", 0.0)))
        if samples < 1:
            raise ConfigError(f"learned_grasp.samples={samples} must be at least 1 (candidates scored per object)")
        if planned < 0:
            raise ConfigError(f"learned_grasp.planned={planned} must be 0 or more (the analytic planner's candidates)")
        if reach < 0:
            raise ConfigError(f"learned_grasp.reach={reach} must be 0 or more (candidates checked for reach; 0: none)")
        self.reach = int(reach)
        self.grasp, self.samples, self.meta = grasp, int(samples), payload.get("meta", {})
        # P(lift) = sigmoid(logit / temperature + bias), fitted at training (1 and 0: a network without them).
        self.temperature = float(self.meta.get("temperature", 1.0))
        self.bias = float(self.meta.get("bias", 0.0))
        self.planned = int(planned)
        self.planner = AntipodalGraspPlanner(grasp) if planned else None
        self.screen = Float32Screen(self.network)

    @torch.no_grad()
    def calibrated(self, logit: float) -> float:
        """The logit of P(lift) after the export's calibration (the raw logit where it has none: the same float)."""
        if self.temperature == 1.0 and self.bias == 0.0:
            return logit
        return logit / self.temperature + self.bias

    @torch.no_grad()
    def scores(self, crops: np.ndarray, grasps: np.ndarray) -> np.ndarray:
        """The logits of P(lift) for crops (N, 2, 32, 32) and (opening, depth) (N, 2), on their grid."""
        logits = self.network(torch.from_numpy(crops).to(NETWORK_DTYPE), torch.from_numpy(grasps).to(NETWORK_DTYPE))
        return on_grid(logits.numpy(), ASP_VALUE_GRID)

    @torch.no_grad()
    def rough_scores(self, crops: np.ndarray, grasps: np.ndarray) -> np.ndarray:
        """The float32 screen's logits (not on a grid: they only choose what is scored again in float64)."""
        return self.screen(torch.from_numpy(crops).float(), torch.from_numpy(grasps).float()).numpy()

    @torch.no_grad()
    def best(
        self, crops: np.ndarray, grasps: np.ndarray, rough: np.ndarray | None = None, alive: np.ndarray | None = None
    ) -> tuple[int, float]:
        """The index of the highest-scored candidate and its logit, as ``argmax(scores(crops, grasps))`` gives them
        (the first of ties), with the float32 screen in front (module docstring): of those where ``alive`` (all
        where None), given the screen's ``rough`` logits where they are already known."""
        rough = self.rough_scores(crops, grasps) if rough is None else rough
        if alive is not None:
            rough = np.where(alive, rough, -np.inf)
        contenders = np.flatnonzero(rough >= rough.max() - SCREEN_MARGIN)
        exact = self.scores(crops[contenders], grasps[contenders])
        pick = int(np.argmax(exact))
        return int(contenders[pick]), float(exact[pick])

    def score(self, scene: SceneObservation, ooi: int, candidates: list[Candidate]) -> np.ndarray:
        """The logits of P(lift) of ``candidates`` on object ``ooi``, in one batch, on their grid."""
        return self.scores(*self.inputs(scene, ooi, candidates))

    def inputs(self, scene: SceneObservation, ooi: int, candidates: list[Candidate]) -> tuple[np.ndarray, np.ndarray]:
        """The network's inputs for ``candidates`` on object ``ooi``: crops (N, 2, 32, 32) and (opening, depth) (N, 2),
        or with the approach (opening, depth, tilt about, tilt across) (N, 4)."""
        crops = grasp_crops(scene, scene.masks[ooi], [(c.centre_uv, c.angle, c.pad_height) for c in candidates])
        rows = [[c.opening, c.top - c.pad_height, *(c.tilt if self.approach else ())] for c in candidates]
        return crops, np.array(rows, np.float32).reshape(len(candidates), 4 if self.approach else 2)

    def plan(self, scene: SceneObservation, ooi: int) -> PlannedGrasp | None:
        rng = np.random.default_rng(self.grasp.seed)
        candidates = sample_candidates(scene, ooi, rng, self.samples, self.grasp)
        if candidates and self.planner is not None:
            candidates += planned_candidates(scene, ooi, self.planner, rng, self.planned - 1)[: self.planned]
        if candidates and self.tilted:
            candidates += sample_tilted(scene, ooi, rng, self.tilted, self.grasp, self.max_tilt)
        if not candidates:
            return None
        crops, grasps = self.inputs(scene, ooi, candidates)
        rough = self.rough_scores(crops, grasps)
        best, logit = self.best(crops, grasps, rough)
        first = plan = self.planned_grasp(scene, candidates[best], logit)
        if not self.reach or scene.reach is None:
            return plan
        alive = np.ones(len(candidates), bool)
        for tried in range(1, min(self.reach, len(candidates)) + 1):
            if scene.reach(plan.centre, plan.axis_angle, plan.width, plan.depth, plan.tilt) == "ok":
                return plan
            alive[best] = False
            if tried == self.reach or not alive.any():
                break
            best, logit = self.best(crops, grasps, rough, alive)
            plan = self.planned_grasp(scene, candidates[best], logit)
        return first  # none of those checked is executable: the best-scored, which the primitive will refuse

    def planned_grasp(self, scene: SceneObservation, chosen: Candidate, logit: float) -> PlannedGrasp:
        """The grasp of candidate ``chosen`` with network logit ``logit`` (its quality the calibrated P(lift))."""
        centre, axis = world_grasp(scene, chosen)
        half = chosen.opening / 2.0 / scene.metres_per_pixel(scene.camera_height - chosen.top)
        offset = half * np.array([math.cos(chosen.angle), math.sin(chosen.angle)])
        u, v = chosen.centre_uv
        return PlannedGrasp(
            centre=centre,
            axis_angle=axis,
            width=chosen.opening,
            depth=chosen.top - chosen.pad_height,
            quality=logistic_quality(self.calibrated(logit)),
            contacts=((float(u - offset[0]), float(v - offset[1])), (float(u + offset[0]), float(v + offset[1]))),
            tilt=chosen.tilt,
        )

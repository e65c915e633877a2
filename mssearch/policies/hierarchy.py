"""The hierarchical policy of Mechanical Search (paper §III): object ranking pi_1, then for the object of
interest the action selection policy (ASP) picks skip | grasp | push from the qualities that the grasp and push
policies report (q in [0, 1], or -1 when a policy finds no action).

ASPs and push policies are plug-ins behind two small protocols; a setup (``conf/setup/N.yaml``) names which
ones are composed (``mssearch/policies/setups.py``), so setups differ by components, not by branches in the code.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mssearch.perception.scene import SceneObservation
from mssearch.policies.fsp import PlannedPush
from mssearch.policies.grasp import PlannedGrasp

INFEASIBLE = -1.0
ACTIONS = ("skip", "grasp", "push")
# A push that left its OOI's visible mask overlapping the one before by at least this IoU did not move it.
REPEAT_IOU = 0.95


class PushPolicy(Protocol):
    def plan(self, scene: SceneObservation, ooi: int) -> PlannedPush | None: ...


class GraspPolicy(Protocol):
    def plan(self, scene: SceneObservation, ooi: int) -> PlannedGrasp | None: ...


class ActionSelection(Protocol):
    def select(self, scene: SceneObservation, ooi: int, q_grasp: float, q_push: float) -> str:
        """One of ``ACTIONS``."""
        ...


def rank_objects(scene: SceneObservation) -> list[int]:
    """pi_1: the target first when it is known (visible enough), then the other visible objects by visible
    area, largest first (ties by body id, for determinism)."""
    areas = scene.perception.areas
    target = scene.perception.target
    others = sorted((body for body in areas if body != target), key=lambda body: (-areas[body], body))
    return ([target] if target is not None else []) + others


class HeuristicAsp:
    """Mechanical Search's rule: grasp if q_grasp >= t_grasp, else push if q_push >= t_push, else skip."""

    def __init__(self, grasp_threshold: float, push_threshold: float) -> None:
        self.grasp_threshold = grasp_threshold
        self.push_threshold = push_threshold

    def select(self, scene: SceneObservation, ooi: int, q_grasp: float, q_push: float) -> str:
        if q_grasp >= self.grasp_threshold:
            return "grasp"
        if q_push >= self.push_threshold:
            return "push"
        return "skip"


def mask_iou(first: np.ndarray, second: np.ndarray) -> float:
    """Intersection over union of two boolean masks (0 for two empty masks)."""
    union = np.count_nonzero(first | second)
    return np.count_nonzero(first & second) / union if union else 0.0


class RepeatGuard:
    """Keeps a deterministic hierarchy from repeating a push that did nothing (not in the paper).

    After an executed push, :meth:`update` compares the OOI's visible mask before and after it: when they overlap
    by at least ``iou`` the object did not move, and pushing that object is *blocked*: the hierarchy plans no push
    for it (quality -1, as infeasible) while its mask stays within ``iou`` of the mask after the futile push. Once
    the object moved, or a neighbour covered or uncovered part of it, the block lifts. Facing the same scene, the
    same push policy plans the same push again (a ball against the wall, pushed 25 times), where moving on to the
    next ranked object changes the scene. Grasps are not guarded: a failed grasp nudges its object, and a retry
    often lifts it (docs/decisions.md).
    """

    def __init__(self, iou: float = REPEAT_IOU) -> None:
        self.iou = iou
        self._futile: dict[int, np.ndarray] = {}  # OOI -> its mask after a push that did not move it
        self.blocked = 0

    def reset(self) -> None:
        self._futile.clear()
        self.blocked = 0

    def update(self, decision: Decision, before: SceneObservation, after: SceneObservation) -> None:
        if decision.action != "push":
            return
        old, new = before.masks.get(decision.ooi), after.masks.get(decision.ooi)
        if old is not None and new is not None and mask_iou(old, new) >= self.iou:
            self._futile[decision.ooi] = new

    def allows_push(self, scene: SceneObservation, ooi: int) -> bool:
        """False while pushing ``ooi`` is blocked (see the class docstring); counts the blocks."""
        futile = self._futile.get(ooi)
        if futile is None:
            return True
        mask = scene.masks.get(ooi)
        if mask is not None and mask_iou(futile, mask) >= self.iou:
            self.blocked += 1
            return False
        del self._futile[ooi]
        return True


@dataclass
class Decision:
    """What the hierarchy decided for one OOI, with both plans, their qualities and planning times (ms)."""

    ooi: int
    action: str
    q_grasp: float
    q_push: float
    grasp: PlannedGrasp | None
    push: PlannedPush | None
    grasp_ms: float
    push_ms: float
    asp_ms: float


@dataclass
class HierarchicalPolicy:
    """A ranking, a grasp policy, a push policy and an ASP, composed."""

    grasp_policy: GraspPolicy
    push_policy: PushPolicy
    asp: ActionSelection
    ranking: Callable[[SceneObservation], list[int]] = rank_objects
    repeat_guard: RepeatGuard | None = None

    def begin_episode(self) -> None:
        """Forget what earlier episodes did (the repeat guard's blocks)."""
        if self.repeat_guard is not None:
            self.repeat_guard.reset()

    def executed(self, decision: Decision, before: SceneObservation, after: SceneObservation) -> None:
        """Tell the hierarchy what an executed decision did: the scenes observed before and after it."""
        if self.repeat_guard is not None:
            self.repeat_guard.update(decision, before, after)

    def decide(self, scene: SceneObservation, ooi: int) -> Decision:
        """Plan both primitives for ``ooi`` (but not a push the repeat guard blocks) and let the ASP choose; an
        infeasible choice becomes skip."""
        start = time.perf_counter()
        grasp = self.grasp_policy.plan(scene, ooi)
        planned = time.perf_counter()
        guarded = self.repeat_guard is not None and not self.repeat_guard.allows_push(scene, ooi)
        push = None if guarded else self.push_policy.plan(scene, ooi)
        pushed = time.perf_counter()
        q_grasp = grasp.quality if grasp is not None else INFEASIBLE
        q_push = push.quality if push is not None else INFEASIBLE
        action = self.asp.select(scene, ooi, q_grasp, q_push)
        if (action == "grasp" and grasp is None) or (action == "push" and push is None):
            action = "skip"
        done = time.perf_counter()
        return Decision(
            ooi,
            action,
            q_grasp,
            q_push,
            grasp,
            push,
            1000 * (planned - start),
            1000 * (pushed - planned),
            1000 * (done - pushed),
        )

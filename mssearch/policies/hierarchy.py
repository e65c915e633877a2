"""The hierarchical policy of Mechanical Search (paper §III): object ranking pi_1, then for the object of
interest the action selection policy (ASP) picks skip | grasp | push from the qualities that the grasp and push
policies report (q in [0, 1], or -1 when a policy finds no action).

ASPs and push policies are plug-ins behind two small protocols; a setup (``conf/setup/N.yaml``) names which
ones are composed (``mssearch/policies/setups.py``), so setups differ by components, not by branches in the code.

Both policies of this module turn a scene into :meth:`decisions`, in the order the rollout tries them (the first
executed one is the step's action): :class:`HierarchicalPolicy` (the paper's) asks its ASP about one object at a
time in the ranking's order, so a skip passes to the next object; :class:`PairSelectionPolicy` (setup 5, beyond the
paper: its conclusion names learning the ranking as future work) plans both primitives for every visible object and
tries the feasible (object, action) pairs best first, as a :class:`PairScorer` (``policies/learned/selection.py``)
values them: there is no skip, and an episode ends for want of action only when no object has a feasible grasp or
push.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from functools import cache
from typing import Protocol

import numpy as np

from mssearch.perception.scene import SceneObservation
from mssearch.policies.fsp import PlannedPush
from mssearch.policies.grasp import PlannedGrasp

INFEASIBLE = -1.0
ACTIONS = ("skip", "grasp", "push")
PRIMITIVES = ACTIONS[1:]  # what a (object, action) pair of the learned selection may do
# A push that left its OOI's visible mask overlapping the one before by at least this IoU did not move it.
REPEAT_IOU = 0.95


class PushPolicy(Protocol):
    def plan(self, scene: SceneObservation, ooi: int) -> PlannedPush | None: ...


class GraspPolicy(Protocol):
    def plan(self, scene: SceneObservation, ooi: int) -> PlannedGrasp | None: ...


class PairScorer(Protocol):
    def values(self, scene: SceneObservation, plans: list[Decision]) -> np.ndarray:
        """(len(plans), 2): the value of grasping (column 0) and of pushing (column 1) each planned object."""
        ...


class ActionSelection(Protocol):
    def select(self, scene: SceneObservation, ooi: int, q_grasp: float, q_push: float) -> str:
        """One of ``ACTIONS``."""
        ...


# The episode seed's stream for the ranking's tie-break; a heap draws from the streams (heap,) and (heap, rebuild),
# heap sizes being far below this key.
TIE_STREAM = 7_919


@cache
def _tie_draw(seed: int, body: int) -> float:
    return float(np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(TIE_STREAM, body))).random())


@dataclass(frozen=True)
class TieOrder:
    """How the ranking orders objects of equal visible area in one episode: by a draw per body from the episode
    seed's own stream, the same at every step of the episode and on every machine, and unrelated to the order in
    which the heap was spawned (by body id, the target, spawned first, won every tie while too little of it was
    visible for it to be known and ranked first). Without a seed (a scene outside an episode): by body id."""

    seed: int | None = None

    def __call__(self, body: int) -> float:
        return float(body) if self.seed is None else _tie_draw(self.seed, body)


BY_BODY = TieOrder()


def rank_objects(scene: SceneObservation, ties: TieOrder = BY_BODY) -> list[int]:
    """pi_1: the target first when it is known (visible enough), then the other visible objects by visible
    area, largest first (equal areas in the order of ``ties``, a seeded draw per episode)."""
    areas = scene.perception.areas
    target = scene.perception.target
    others = sorted((body for body in areas if body != target), key=lambda body: (-areas[body], ties(body), body))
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
        """False while pushing ``ooi`` is blocked (see the class docstring). The policy counts the blocks of the
        plans it decides on (``blocked``), so that planning an object only to observe it counts none."""
        futile = self._futile.get(ooi)
        if futile is None:
            return True
        mask = scene.masks.get(ooi)
        if mask is not None and mask_iou(futile, mask) >= self.iou:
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
    blocked: bool = False  # the repeat guard blocked this object's push

    def offers(self, action: str) -> bool:
        """Whether ``action`` can be executed: skip always, a grasp or a push when one was planned."""
        return action == "skip" or (self.grasp if action == "grasp" else self.push) is not None


@dataclass(kw_only=True)
class Planner:
    """What both policies share: a grasp policy and a push policy, the repeat guard and the object ranking.
    :meth:`plan` plans both primitives for one object once per observed scene (a second call for the same scene and
    object returns the same plan: a recorder that observes every object does not plan twice, nor change what the
    policy decides)."""

    grasp_policy: GraspPolicy
    push_policy: PushPolicy
    repeat_guard: RepeatGuard | None = None
    ranking: Callable[[SceneObservation, TieOrder], list[int]] = rank_objects
    _ties: TieOrder = field(default_factory=TieOrder, init=False, repr=False)
    _scene: SceneObservation | None = field(default=None, init=False, repr=False)
    _plans: dict[int, Decision] = field(default_factory=dict, init=False, repr=False)

    def begin_episode(self, seed: int | None) -> None:
        """Forget what earlier episodes did (the repeat guard's blocks); the ranking's ties follow ``seed``."""
        if self.repeat_guard is not None:
            self.repeat_guard.reset()
        self._ties = TieOrder(seed)
        self._scene, self._plans = None, {}

    def rank(self, scene: SceneObservation) -> list[int]:
        """The objects of ``scene`` in the ranking's order (pi_1), ties as this episode's seed draws them."""
        return self.ranking(scene, self._ties)

    def executed(self, decision: Decision, before: SceneObservation, after: SceneObservation) -> None:
        """Tell the policy what an executed decision did: the scenes observed before and after it."""
        if self.repeat_guard is not None:
            self.repeat_guard.update(decision, before, after)

    def plan(self, scene: SceneObservation, ooi: int) -> Decision:
        """Both primitives planned for ``ooi`` (but not a push the repeat guard blocks), as a skip with their
        qualities (-1 for none) and planning times; cached for this scene."""
        if scene is not self._scene:
            self._scene, self._plans = scene, {}
        if ooi not in self._plans:
            start = time.perf_counter()
            grasp = self.grasp_policy.plan(scene, ooi)
            planned = time.perf_counter()
            blocked = self.repeat_guard is not None and not self.repeat_guard.allows_push(scene, ooi)
            push = None if blocked else self.push_policy.plan(scene, ooi)
            pushed = time.perf_counter()
            self._plans[ooi] = Decision(
                ooi,
                "skip",
                grasp.quality if grasp is not None else INFEASIBLE,
                push.quality if push is not None else INFEASIBLE,
                grasp,
                push,
                1000 * (planned - start),
                1000 * (pushed - planned),
                0.0,
                blocked,
            )
        return self._plans[ooi]

    def _count_blocked(self, decision: Decision) -> None:
        if decision.blocked and self.repeat_guard is not None:
            self.repeat_guard.blocked += 1


@dataclass(kw_only=True)
class HierarchicalPolicy(Planner):
    """A ranking, a grasp policy, a push policy and an ASP, composed (the paper's hierarchy, setups 1-4)."""

    asp: ActionSelection

    def decide(self, scene: SceneObservation, ooi: int) -> Decision:
        """Plan both primitives for ``ooi`` and let the ASP choose; an infeasible choice becomes skip."""
        plan = self.plan(scene, ooi)
        self._count_blocked(plan)
        start = time.perf_counter()
        action = self.asp.select(scene, ooi, plan.q_grasp, plan.q_push)
        if not plan.offers(action):
            action = "skip"
        return replace(plan, action=action, asp_ms=1000 * (time.perf_counter() - start))

    def decisions(self, scene: SceneObservation) -> Iterator[Decision]:
        """The ASP's decision for each ranked object in turn, skips included (the rollout moves past them)."""
        for ooi in self.rank(scene):
            yield self.decide(scene, ooi)


@dataclass(kw_only=True)
class PairSelectionPolicy(Planner):
    """Setup 5 (see the module docstring): every visible object planned, the feasible (object, action) pairs tried
    in the order of ``scorer``'s values, highest first (ties: the ranking's order, grasp before push). A grasp is a
    feasible pair where its quality is at least ``grasp_threshold`` (0: every planned grasp). Each decision's
    ``asp_ms`` is the time the scorer took for the whole scene."""

    scorer: PairScorer
    grasp_threshold: float = 0.0

    def decisions(self, scene: SceneObservation) -> Iterator[Decision]:
        plans = [self.plan(scene, ooi) for ooi in self.rank(scene)]
        for plan in plans:
            self._count_blocked(plan)
        if not plans:
            return
        start = time.perf_counter()
        values = np.asarray(self.scorer.values(scene, plans), dtype=float).reshape(len(plans), 2)
        scored_ms = 1000 * (time.perf_counter() - start)
        pairs = [
            (-values[index, column], index, column)
            for index, plan in enumerate(plans)
            for column, action in enumerate(PRIMITIVES)
            if plan.offers(action) and (action != "grasp" or plan.q_grasp >= self.grasp_threshold)
        ]
        for _, index, column in sorted(pairs):
            yield replace(plans[index], action=PRIMITIVES[column], asp_ms=scored_ms)

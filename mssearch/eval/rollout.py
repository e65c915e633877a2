"""One Mechanical Search episode with the paper's stop criteria (paper §VI-B), as a JSON-ready record.

The episode ends with success when the target lies in the drop region; with failure when the target left the
bin anywhere else (``target_left_bin``), when ``max_actions`` actions were executed without success
(``max_actions``), or when every visible object was skipped (``no_action``). Only executed pushes and grasps
count as actions; a skip, or a primitive that its kinematic pre-check refused, moves on to the next object.
After an executed action the scene is observed again and the ranking starts over.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from mssearch.eval.records import ActionRecord, EpisodeRecord
from mssearch.perception.scene import SceneObservation, observe
from mssearch.policies.hierarchy import Decision, HierarchicalPolicy, PairSelectionPolicy
from mssearch.seeds import split_name
from mssearch.sim import primitives
from mssearch.sim.camera import Frame
from mssearch.sim.world import World

Policy = HierarchicalPolicy | PairSelectionPolicy


@dataclass
class Step:
    """One decision (skip, or a primitive executed or refused by its pre-check), for recording videos."""

    frame: Frame
    scene: SceneObservation
    decision: Decision
    executed: bool


@dataclass
class Played:
    """What :func:`play` did: why it stopped, the executed actions, how many decisions were tried, refused by a
    primitive's pre-check and blocked by the repeat guard, the physics faults, and (``keep_steps``) every step."""

    stop: str
    actions: list[ActionRecord]
    n_decisions: int
    n_refused: int
    n_blocked: int
    faults: list[str]
    steps: list[Step] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.stop == "success"

    @property
    def n_actions(self) -> int:
        return len(self.actions)


@dataclass
class EpisodeResult:
    record: EpisodeRecord
    steps: list[Step] = field(default_factory=list)


def run_episode(
    world: World,
    policy: Policy,
    seed: int,
    heap: int,
    setup: int,
    max_actions: int,
    min_target_pixels: int,
    keep_steps: bool = False,
    recorder: Recorder | None = None,
) -> EpisodeResult:
    """Build the heap of ``seed`` and run the hierarchy on it until a stop criterion; returns the record."""
    clock = time.perf_counter()
    steps_before = world.sim_steps
    trial = world.new_trial(seed, heap)
    played = play(world, policy, seed, max_actions, min_target_pixels, keep_steps, recorder)
    record = EpisodeRecord(
        success=played.success,
        stop=played.stop,
        n_actions=played.n_actions,
        n_decisions=played.n_decisions,
        n_refused=played.n_refused,
        n_blocked=played.n_blocked,
        actions=played.actions,
        faults=played.faults,
        setup=setup,
        heap=heap,
        seed=seed,
        split=split_name(seed),
        target=trial.target_name,
        rebuilds=trial.rebuilds,
        outside_bin_at_start=trial.outside_bin,
        sim_steps=world.sim_steps - steps_before,
        wall_s=time.perf_counter() - clock,
    )
    return EpisodeResult(record, played.steps)


class Recorder(Protocol):
    """What :func:`play` tells an observer of the episode (``rl/selection/data.py`` stores the selection's
    observations of every scene this way)."""

    def observed(self, world: World, scene: SceneObservation, policy: Policy) -> None: ...

    def acted(self, world: World, decision: Decision) -> None: ...

    def refused(self, world: World, decision: Decision) -> None: ...

    def ended(self, world: World, stop: str) -> None: ...


@dataclass
class Recorders:
    """Several recorders riding along one episode, told everything in their order."""

    recorders: list[Recorder]

    def observed(self, world: World, scene: SceneObservation, policy: Policy) -> None:
        for recorder in self.recorders:
            recorder.observed(world, scene, policy)

    def acted(self, world: World, decision: Decision) -> None:
        for recorder in self.recorders:
            recorder.acted(world, decision)

    def refused(self, world: World, decision: Decision) -> None:
        for recorder in self.recorders:
            recorder.refused(world, decision)

    def ended(self, world: World, stop: str) -> None:
        for recorder in self.recorders:
            recorder.ended(world, stop)


def play(
    world: World,
    policy: Policy,
    seed: int,
    max_actions: int,
    min_target_pixels: int,
    keep_steps: bool = False,
    recorder: Recorder | None = None,
) -> Played:
    """Run the hierarchy on the world as it is now until a stop criterion (the loop of the module docstring):
    each step, the policy's decisions for the observed scene are tried in order until one is executed.
    ``seed`` (the heap's) seeds the episode's own draws: the ranking's tie-break."""
    actions: list[ActionRecord] = []
    decisions = refused = 0
    kept: list[Step] = []
    stop = None
    last: tuple[Decision, SceneObservation] | None = None
    policy.begin_episode(seed)
    while stop is None:
        stop = _stop_reason(world, len(actions), max_actions)
        if stop is not None:
            break
        frame = world.render()
        scene = observe(world, frame, min_target_pixels)
        if last is not None:
            policy.executed(last[0], last[1], scene)
        if recorder is not None:
            recorder.observed(world, scene, policy)
        acted = False
        for decision in policy.decisions(scene):
            decisions += 1
            if decision.action == "skip":
                if keep_steps:
                    kept.append(Step(frame, scene, decision, False))
                continue
            before = world.pose(decision.ooi)[0]
            outcome = execute_decision(world, decision)
            if keep_steps:
                kept.append(Step(frame, scene, decision, outcome.executed))
            if not outcome.executed:
                refused += 1
                if recorder is not None:
                    recorder.refused(world, decision)
                continue
            actions.append(_action_record(world, decision, outcome, before))
            if recorder is not None:
                recorder.acted(world, decision)
            last = (decision, scene)
            acted = True
            break
        if not acted:
            stop = _stop_reason(world, len(actions), max_actions) or "no_action"
    if recorder is not None:
        recorder.ended(world, stop)
    blocked = policy.repeat_guard.blocked if policy.repeat_guard is not None else 0
    return Played(stop, actions, decisions, refused, blocked, world.faults(), kept)


def _stop_reason(world: World, executed: int, max_actions: int) -> str | None:
    if world.target_in_drop_region():
        return "success"
    position, _ = world.pose(world.target)
    if not np.all(np.isfinite(position)):
        return "sim_fault"
    if world.target_left_bin():
        return "target_left_bin"
    if executed >= max_actions:
        return "max_actions"
    return None


def execute_decision(world: World, decision: Decision) -> primitives.Outcome:
    """Run the primitive that ``decision.action`` names with its planned arguments."""
    if decision.action == "grasp":
        grasp = decision.grasp
        assert grasp is not None
        return primitives.grasp(world, grasp.centre, grasp.axis_angle, grasp.width, grasp.depth, grasp.tilt)
    push = decision.push
    assert push is not None
    return primitives.push(world, push.start, push.direction, push.yaw, push.distance)


def _action_record(world: World, decision: Decision, outcome: primitives.Outcome, before: np.ndarray) -> ActionRecord:
    """What an executed action did; ``moved_m``: how far (m, in x and y) the object of interest moved, a pushed one
    in the bin or a lifted one to its destination."""
    quality = decision.q_grasp if decision.action == "grasp" else decision.q_push
    planning = decision.grasp_ms if decision.action == "grasp" else decision.push_ms
    return ActionRecord(
        type=decision.action,
        object=world.objects[decision.ooi],
        is_target=decision.ooi == world.target,
        quality=quality,
        q_grasp=decision.q_grasp,
        q_push=decision.q_push,
        planning_ms=planning,
        grasp_planning_ms=decision.grasp_ms,
        push_planning_ms=decision.push_ms,
        asp_ms=decision.asp_ms,
        execution_s=outcome.wall_s,
        lifted=outcome.lifted,
        delivered=outcome.delivered,
        at_rest=outcome.at_rest,
        bin_collision=outcome.bin_collision,
        sim_steps=outcome.sim_steps,
        moved_m=round(float(np.linalg.norm(world.pose(decision.ooi)[0][:2] - before[:2])), 6),
    )


def timing_free(record: EpisodeRecord | dict[str, Any]) -> dict[str, Any]:
    """The record (or its JSON line) without its wall-clock fields: what must be identical across workers and
    reruns."""
    record = record.to_dict() if isinstance(record, EpisodeRecord) else record
    timing = {"wall_s", "planning_ms", "grasp_planning_ms", "push_planning_ms", "asp_ms", "execution_s"}
    cleaned = {key: value for key, value in record.items() if key not in timing}
    cleaned["actions"] = [{k: v for k, v in action.items() if k not in timing} for action in record["actions"]]
    return cleaned


RUN_STAMPS = ("config_id", "git_commit", "schema")  # what the run that wrote a record stamps on it


def outcome_of(record: EpisodeRecord | dict[str, Any]) -> dict[str, Any]:
    """The record without its wall-clock fields and its run's stamps: what two runs of the same episode must agree
    on (the golden-record test, ``scripts/same_records.py``)."""
    return {key: value for key, value in timing_free(record).items() if key not in RUN_STAMPS}

"""A physics oracle for grasp decisions: would any grasp have lifted the target here, and did the policy offer one?

The benchmark's measure counts retrieved targets; it cannot say whether a lost episode lost because no grasp of
the target existed or because none was offered. The oracle answers that decision by decision (validation and train
heaps only: it steers choices). A :class:`GraspOracle` rides along :func:`~mssearch.eval.rollout.play` as a
recorder (``eval.oracle.candidates=K`` in ``mssearch eval``). At every observed scene in which the target is known
(visible enough to be ranked first), it

1. saves the episode world's physics state to a file (``World.save_state_file``) and restores it in a world of its
   own that holds the same trial's bodies (then keeps it there in memory for every grasp of the decision), so that
   the episode goes on from exactly the state it was in: the records with the oracle are the records without it;
2. asks each judged grasp policy (``eval.oracle.grasps``: the analytic planner, the learned grasp) for its plan of
   the target, *offered* where its quality reaches the policy's own threshold (0 for the analytic planner, 0.5
   for the learned one's P(lift)), and executes every planned grasp there: approach, descent, squeeze and lift
   (``primitives.lift``, the benchmark's own motions in physics), lifted when the target came up;
3. unless a judge's plan lifted it already, executes grasp candidates sampled on the target's mask (centres half
   on its edge, uniform axis angles, pad depths between ``grasp.min_depth`` and ``grasp.max_depth``:
   ``sample_candidates``, the learned grasp's candidates), each from the restored state, until one lifts the target
   (all of them, whatever the judges did, with ``exhaustive``): first ``candidates`` top-down ones, then ``tilted``
   ones whose hand leans up to ``MAX_TILT_DEG`` about and across the closing axis, approaching along its own axis
   (``primitives.lift(tilt=...)``; one the Panda cannot reach is refused by the primitive's kinematic check, not
   executed). The decision is *graspable in physics* when any executed grasp lifts the target, *graspable top-down*
   when a top-down one does. Where a sampled top-down grasp lifts, the analytic planner's checks at its centre and
   angle say which of them would have refused it (``AntipodalGraspPlanner.refusals_at``).

Each episode's rows go into ``oracle/oracle_seed<N>.jsonl`` beside the records (written atomically, once the
episode ends), one row per judged decision; :func:`read_oracle` reads them back and :func:`oracle_table` gives per
target kind the decisions, how many were graspable in physics, and per policy how many it offered, their precision
(the offered grasp lifts) and recall (offered and lifting over graspable in physics). A decision counts whether or
not the episode then acted on the target: the question is what the grasp layer offered to the layer above.

What the oracle does not see: grasps other than the sampled ones (from the side, beyond the tilt, or that push a
neighbour aside first), so "not graspable in physics" means "none of the sampled candidates lifted it".
"""

from __future__ import annotations

import json
import math
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mssearch.config import GraspConfig, OracleConfig
from mssearch.io import atomic_write_text
from mssearch.perception.scene import SceneObservation
from mssearch.policies.grasp import AntipodalGraspPlanner, PlannedGrasp
from mssearch.policies.hierarchy import Decision, GraspPolicy
from mssearch.policies.learned.grasp_candidates import Candidate, sample_candidates, sample_tilted, world_grasp
from mssearch.sim import primitives
from mssearch.sim.world import World

FOLDER = "oracle"
PREFIX = "oracle_"
# The stream of an episode seed from which the oracle draws its candidates (a heap's are (heap,), (heap, rebuild)).
ORACLE_STREAM = 104_729
# The tilted candidates lean up to this far (degrees) about and across the closing axis, as far as the labels'
# default (grasp_data.max_tilt_deg).
MAX_TILT_DEG = 30.0


@dataclass
class Judge:
    """A grasp policy under judgement: its component name, the policy, and the quality from which it offers."""

    name: str
    policy: GraspPolicy
    threshold: float


@dataclass
class Lift:
    """One grasp executed from a decision's state: lifted (the target came up), and why it was not executed."""

    lifted: bool
    executed: bool
    reason: str


def execute_from(
    world: World,
    state: int | str,
    centre: Any,
    axis_angle: float,
    width: float,
    depth: float,
    tilt: tuple[float, float] = (0.0, 0.0),
) -> Lift:
    """Restore ``state`` in ``world`` and run the benchmark's approach, descent, squeeze and lift; lifted when what
    came up is the world's target."""
    world.restore_state(state)
    outcome = primitives.lift(world, centre, axis_angle, width, depth, until_decided=True, tilt=tilt)
    return Lift(bool(outcome.lifted and outcome.grasped == world.target), outcome.executed, outcome.reason)


def execute_candidate(world: World, state: int | str, scene: SceneObservation, candidate: Candidate) -> Lift:
    centre, axis = world_grasp(scene, candidate)
    depth = candidate.top - candidate.pad_height
    return execute_from(world, state, centre, axis, candidate.opening, depth, candidate.tilt)


def execute_plan(world: World, state: int | str, plan: PlannedGrasp) -> Lift:
    return execute_from(world, state, plan.centre, plan.axis_angle, plan.width, plan.depth, plan.tilt)


@dataclass
class GraspOracle:
    """See the module docstring: ``world`` is the oracle's own (built from the episode's world spec), ``judges``
    the grasp policies whose offers it executes, ``grasp`` the candidates' settings, ``settings`` its own
    (``eval.oracle``)."""

    world: World
    judges: list[Judge]
    grasp: GraspConfig
    settings: OracleConfig
    rows: list[dict] = field(default_factory=list)
    _episode: dict = field(default_factory=dict)
    _actions: int = 0
    _directory: tempfile.TemporaryDirectory | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.planner = AntipodalGraspPlanner(self.grasp)
        self._directory = tempfile.TemporaryDirectory(prefix="mssearch-oracle-")
        self._saved = 0

    def begin(self, seed: int, heap: int, setup: int) -> None:
        """Build the episode's trial in the oracle's world too (the same bodies, so that states restore there)."""
        self.world.new_trial(seed, heap)
        self.rows, self._actions = [], 0
        self._episode = {"setup": setup, "heap": heap, "seed": seed}

    # ------------------------------------------------------------------ the recorder protocol of play()
    def observed(self, world: World, scene: SceneObservation, policy: object) -> None:
        target = scene.perception.target
        row: dict[str, Any] = {
            **self._episode,
            "actions": self._actions,
            "target": world.objects[world.target],
            "known": target is not None,
            "pixels": int(np.count_nonzero(scene.masks[world.target])) if world.target in scene.masks else 0,
        }
        row["judged"] = target is not None and self._actions % self.settings.every == 0
        if row["judged"]:
            row.update(self.judge(world, scene, target))
        self.rows.append(row)

    def acted(self, world: World, decision: Decision) -> None:
        self.rows[-1]["acted"] = {"action": decision.action, "on_target": decision.ooi == world.target}
        self._actions += 1

    def refused(self, world: World, decision: Decision) -> None:
        pass

    def ended(self, world: World, stop: str) -> None:
        pass

    # ------------------------------------------------------------------ the judgement
    def judge(self, world: World, scene: SceneObservation, ooi: int) -> dict:
        """One decision on object ``ooi`` of ``world`` (left as it was): each judge's offer and whether its plan
        lifts, and the sampled candidates until the first that lifts."""
        # The episode's state, by a file of its own (World.save_state_file), restored once into the oracle's world
        # and kept there in memory for every grasp of this decision.
        self._saved += 1
        path = Path(self._directory.name) / f"state_{self._saved}.bullet"
        self.world.restore_state(world.save_state_file(path))
        path.unlink()
        state = self.world.save_state()
        try:
            return self._judge(scene, ooi, state)
        finally:
            self.world.discard_state(state)

    def _judge(self, scene: SceneObservation, ooi: int, state: int) -> dict:
        judged = {}
        for judge in self.judges:
            plan = judge.policy.plan(scene, ooi)
            entry: dict[str, Any] = {"planned": plan is not None, "quality": -1.0, "offered": False, "lifted": None}
            if plan is not None:
                lift = execute_plan(self.world, state, plan)
                entry.update(quality=float(plan.quality), offered=plan.quality >= judge.threshold, lifted=lift.lifted)
                entry["refused"] = None if lift.executed else lift.reason
            judged[judge.name] = entry
        planned_lift = any(entry["lifted"] for entry in judged.values())
        settings, seed = self.settings, self._episode["seed"]
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(ORACLE_STREAM, self._actions)))
        groups = {
            "top_down": sample_candidates(scene, ooi, rng, settings.candidates, self.grasp),
            "tilted": sample_tilted(scene, ooi, rng, settings.tilted, self.grasp, math.radians(MAX_TILT_DEG)),
        }
        lifting: dict[str, list[int]] = {"top_down": [], "tilted": []}
        tried, refusals = 0, Counter()
        for kind, drawn in groups.items():  # every top-down candidate before any tilted one
            for index, candidate in enumerate(drawn):
                if not settings.exhaustive and (planned_lift or lifting["top_down"] or lifting["tilted"]):
                    break
                lift = execute_candidate(self.world, state, scene, candidate)
                tried += 1
                if not lift.executed:
                    refusals[f"{kind}:{lift.reason}"] += 1
                if lift.lifted:
                    lifting[kind].append(index)
        top_down = groups["top_down"]
        reasons = self.planner.refusals_at(
            scene, ooi, [(top_down[i].centre_uv, top_down[i].angle) for i in lifting["top_down"]]
        )
        graspable_top_down = planned_lift or bool(lifting["top_down"])
        return {
            "graspable": graspable_top_down or bool(lifting["tilted"]),
            "graspable_top_down": graspable_top_down,
            "tried": tried,
            "not_executed": dict(sorted(refusals.items())),  # e.g. {"tilted:unreachable": 3}
            "lifting": len(lifting["top_down"]),
            "lifting_tilted": len(lifting["tilted"]),
            "tilts": [list(groups["tilted"][i].tilt) for i in lifting["tilted"]],
            "analytic_refusals": reasons,
            "judges": judged,
        }

    def close(self) -> None:
        self.world.close()
        if self._directory is not None:
            self._directory.cleanup()


def write_oracle(folder: Path, seed: int, rows: list[dict]) -> Path:
    """The episode's oracle rows as ``oracle/oracle_seed<seed>.jsonl`` (atomic: whole or not at all)."""
    path = Path(folder) / FOLDER / f"{PREFIX}seed{seed}.jsonl"
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, "".join(json.dumps(row, sort_keys=True) + "\n" for row in rows))
    return path


def read_oracle(folders: list[Path]) -> pd.DataFrame:
    """Every oracle row below ``folders`` as one table: one row per (decision, judge), the decision's columns
    repeated (``judge`` None for a decision on an unknown target)."""
    rows = []
    for folder in folders:
        for path in sorted(Path(folder).rglob(f"{FOLDER}/{PREFIX}seed*.jsonl")):
            cell = path.parent.parent.name
            for line in path.read_text().splitlines():
                decision = json.loads(line)
                judges = decision.pop("judges", None) or {None: {}}
                for name, judged in judges.items():
                    rows.append({"cell": cell, **decision, "judge": name, **judged})
    return pd.DataFrame(rows)


GROUP = ["setup", "heap", "judge"]


def oracle_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Per setup, heap, judge and target kind (and all kinds): known target decisions, graspable in physics,
    offered, offered and refused by the primitive before it moved (out of reach, or its path hits a bin: an offered
    grasp that cannot lift), offered and lifting, precision (offered and lifting / offered) and recall (offered and
    lifting / graspable)."""
    if frame.empty:
        return pd.DataFrame()
    known = frame[frame["judged"].astype(bool) & frame["judge"].notna()].copy()
    if known.empty:
        return pd.DataFrame()
    known["hit"] = known["offered"].astype(bool) & known["lifted"].fillna(False).astype(bool)
    refused = known["refused"].notna() if "refused" in known else pd.Series(False, index=known.index)
    known["refused_offer"] = known["offered"].astype(bool) & refused
    for column in ("graspable", "graspable_top_down", "offered", "hit", "refused_offer"):  # counts, also of one row
        known[column] = known[column].astype(bool).astype(int)
    everything = known.assign(target="all")
    groups = [column for column in GROUP if column in known] + ["target"]
    grouped = pd.concat([known, everything]).groupby(groups)
    table = grouped.agg(
        decisions=("graspable", "size"),
        graspable=("graspable", "sum"),
        graspable_top_down=("graspable_top_down", "sum"),
        offered=("offered", "sum"),
        offered_refused=("refused_offer", "sum"),
        offered_lifting=("hit", "sum"),
    )
    table["precision"] = table["offered_lifting"] / table["offered"].where(table["offered"] > 0)
    table["recall"] = table["offered_lifting"] / table["graspable"].where(table["graspable"] > 0)
    return table.reset_index()


def reliability_table(frame: pd.DataFrame, bins: int = 10) -> pd.DataFrame:
    """Per judge and bin of its planned grasps' quality: how many were planned and executed, the mean quality and
    the share that lifted the target (the learned grasp's quality is a P(lift): a calibrated one lies on the
    diagonal). Refused plans are left out: they have no physics outcome."""
    if frame.empty or "quality" not in frame:
        return pd.DataFrame()
    planned = frame[frame["judged"].astype(bool) & frame["judge"].notna()]
    planned = planned[planned["planned"].astype(bool) & planned["refused"].isna()].copy()
    if planned.empty:
        return pd.DataFrame()
    planned["bin"] = np.minimum((planned["quality"].clip(0.0, 1.0) * bins).astype(int), bins - 1)
    planned["lifted"] = planned["lifted"].astype(bool)
    table = planned.groupby(["judge", "bin"]).agg(
        grasps=("lifted", "size"), quality=("quality", "mean"), lifted=("lifted", "mean")
    )
    return table.reset_index()


THRESHOLDS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def threshold_table(frame: pd.DataFrame, thresholds: tuple[float, ...] = THRESHOLDS) -> pd.DataFrame:
    """Per setup, heap, judge and threshold t: the target decisions on which the judge's plan would be offered at
    quality >= t, their precision and recall as in :func:`oracle_table`: where a policy's own threshold should lie
    (chosen on validation decisions). The plan and its outcome do not depend on t (every plan is executed), only
    whether it is offered; the decisions themselves are those the episode's own policy reached."""
    if frame.empty or "quality" not in frame:
        return pd.DataFrame()
    known = frame[frame["judged"].astype(bool) & frame["judge"].notna()].copy()
    if known.empty:
        return pd.DataFrame()
    known["quality"] = known["quality"].where(known["planned"].astype(bool))  # no plan: never offered
    known["lifting"] = known["lifted"].fillna(False).astype(bool)
    groups = [column for column in GROUP if column in known]
    rows = []
    for keys, group in known.groupby(groups):
        graspable = int(group["graspable"].astype(bool).sum())
        for threshold in thresholds:
            offered = group["quality"].fillna(-np.inf) >= threshold
            hits = int((offered & group["lifting"]).sum())
            rows.append(
                {
                    **dict(zip(groups, keys)),
                    "threshold": threshold,
                    "decisions": len(group),
                    "graspable": graspable,
                    "offered": int(offered.sum()),
                    "offered_lifting": hits,
                    "precision": hits / offered.sum() if offered.any() else float("nan"),
                    "recall": hits / graspable if graspable else float("nan"),
                }
            )
    return pd.DataFrame(rows)


def refusal_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Per setup and heap: how often each analytic check refuses the sampled grasps that lifted the target (one
    count per lifting grasp; ``""``, accepted, as ``accepted``), most frequent first."""
    if frame.empty or "analytic_refusals" not in frame:
        return pd.DataFrame()
    decisions = frame[frame["judged"].astype(bool)].drop_duplicates(["cell", "seed", "actions"])
    reasons = decisions[["setup", "heap", "analytic_refusals"]].explode("analytic_refusals").dropna()
    if reasons.empty:
        return pd.DataFrame()
    reasons["check"] = reasons["analytic_refusals"].replace("", "accepted")
    table = reasons.groupby(["setup", "heap", "check"]).size().rename("lifting_grasps").reset_index()
    table["share"] = table["lifting_grasps"] / table.groupby(["setup", "heap"])["lifting_grasps"].transform("sum")
    return table.sort_values(["setup", "heap", "lifting_grasps"], ascending=[True, True, False])

"""Episodes stored for the learned selection (setup 5): every step's observation of every visible object, the
heuristic ASP's choice on that same state, and the (object, action) pair executed.

A :class:`SelectionRecorder` rides along :func:`~mssearch.eval.rollout.play` (``eval.observations=true`` in any
``mssearch eval``, or the collection of ``mssearch train selection``). For each observed scene it plans both
primitives for every visible object, in the ranking's order (the policy's plans, cached: what the policy decides is
unchanged, so are the records), and stores per object the ASP's observation of paper §V-A (``observe_plans``) and
which primitives are feasible; and the pair the heuristic ASP would take there (the first ranked object it does
not skip, nor did its kinematic pre-check refuse on that state): the demonstration of DQfD, and the per-decision
comparison with the heuristic. A row whose scene saw
no executed action (the last one of an episode that ended for want of action) is kept with ``chosen`` -1, as the
state the episode was truncated in.

One file per episode, ``selection_<name>.npz`` (written atomically: it exists whole or not at all), holding the
rows padded to the episode's most objects and the episode's record as JSON. :func:`collect_shard` plays shard
``selection_data.shard``'s episodes on train seeds with the behaviour policy and epsilon-exploration
(:class:`ExploringPolicy`), resuming after the episodes already written.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np

from mssearch.config import Config
from mssearch.eval.rollout import Policy, run_episode
from mssearch.perception.scene import SceneObservation
from mssearch.policies.hierarchy import Decision, HeuristicAsp
from mssearch.policies.learned.selection import PAIR_ACTIONS, observe_plans
from mssearch.policies.setups import heuristic_policy, make_policy
from mssearch.seeds import draw_train_seed
from mssearch.sim.factory import make_world
from mssearch.sim.world import World

PREFIX = "selection_"


def pair_index(position: int, action: str) -> int:
    """The flat index of (the ``position``-th ranked object, ``action``): position * 2 + (0 grasp, 1 push)."""
    return 2 * position + PAIR_ACTIONS.index(action)


class SelectionRecorder:
    """See the module docstring; ``heuristic`` is the ASP whose choice is stored beside the executed one."""

    def __init__(self, heuristic: HeuristicAsp) -> None:
        self.heuristic = heuristic
        self.rows: list[dict] = []
        self._pending: dict | None = None
        self.stop: str | None = None

    def observed(self, world: World, scene: SceneObservation, policy: Policy) -> None:
        self._flush()
        ranked = policy.ranking(scene)
        plans = [policy.plan(scene, ooi) for ooi in ranked]
        images, scalars = observe_plans(scene, plans)
        self._pending = {
            "oois": ranked,
            "plans": plans,
            "scene": scene,
            "refused": set(),
            "image": images.astype(np.float16),
            "scalars": scalars,
            "feasible": np.array([[p.grasp is not None, p.push is not None] for p in plans], bool).reshape(-1, 2),
            "chosen": -1,
            "success": False,
        }

    def refused(self, world: World, decision: Decision) -> None:
        assert self._pending is not None, "refused() before observed()"
        self._pending["refused"].add(pair_index(self._pending["oois"].index(decision.ooi), decision.action))

    def acted(self, world: World, decision: Decision) -> None:
        assert self._pending is not None, "acted() before observed()"
        self._pending["chosen"] = pair_index(self._pending["oois"].index(decision.ooi), decision.action)
        self._pending["success"] = world.target_in_drop_region()
        self._flush()

    def ended(self, world: World, stop: str) -> None:
        self._flush()
        self.stop = stop

    def _flush(self) -> None:
        if self._pending is not None:
            pending = self._pending
            pending["heuristic"] = self._heuristic_pair(pending["scene"], pending["plans"], pending["refused"])
            for key in ("plans", "scene", "refused"):
                del pending[key]
            self.rows.append(pending)
            self._pending = None

    def _heuristic_pair(self, scene: SceneObservation, plans: list[Decision], refused: set[int]) -> int:
        for position, plan in enumerate(plans):
            action = self.heuristic.select(scene, plan.ooi, plan.q_grasp, plan.q_push)
            if (action == "grasp" and plan.grasp is not None) or (action == "push" and plan.push is not None):
                if pair_index(position, action) not in refused:
                    return pair_index(position, action)
        return -1

    def arrays(self) -> dict[str, np.ndarray]:
        """The rows, padded to the most objects of any row (``present`` marks real ones)."""
        rows, objects = self.rows, max([len(row["oois"]) for row in self.rows], default=0)
        image = np.zeros((len(rows), objects, 2, 40, 40), np.float16)
        scalars = np.zeros((len(rows), objects, 5), np.float32)
        feasible = np.zeros((len(rows), objects, 2), bool)
        present = np.zeros((len(rows), objects), bool)
        for index, row in enumerate(rows):
            count = len(row["oois"])
            image[index, :count], scalars[index, :count] = row["image"], row["scalars"]
            feasible[index, :count], present[index, :count] = row["feasible"], True
        return {
            "image": image,
            "scalars": scalars,
            "feasible": feasible,
            "present": present,
            "heuristic": np.array([row["heuristic"] for row in rows], np.int16),
            "chosen": np.array([row["chosen"] for row in rows], np.int16),
            "success": np.array([row["success"] for row in rows], bool),
        }


def write_part(path: Path, recorder: SelectionRecorder, record: dict) -> None:
    """One episode's rows and record (its summary: no per-action list), atomically (a temporary file renamed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.parent / f".{path.name}.tmp.npz"
    summary = {key: value for key, value in record.items() if key not in ("actions", "faults")}
    summary["stop"] = recorder.stop or record.get("stop")
    np.savez_compressed(temporary, **recorder.arrays(), record=np.array(json.dumps(summary)))
    os.replace(temporary, path)


class ExploringPolicy:
    """``policy`` with epsilon-exploration: at each step, with probability ``epsilon``, a uniformly drawn feasible
    (object, action) pair is tried first, then the policy's own decisions."""

    def __init__(self, policy: Policy, epsilon: float, rng: np.random.Generator) -> None:
        self.policy, self.epsilon, self.rng = policy, epsilon, rng

    @property
    def repeat_guard(self):  # noqa: ANN201 - the wrapped policy's
        return self.policy.repeat_guard

    def ranking(self, scene: SceneObservation) -> list[int]:
        return self.policy.ranking(scene)

    def plan(self, scene: SceneObservation, ooi: int) -> Decision:
        return self.policy.plan(scene, ooi)

    def begin_episode(self) -> None:
        self.policy.begin_episode()

    def executed(self, decision: Decision, before: SceneObservation, after: SceneObservation) -> None:
        self.policy.executed(decision, before, after)

    def decisions(self, scene: SceneObservation) -> Iterator[Decision]:
        if self.epsilon > 0 and self.rng.random() < self.epsilon:
            plans = [self.policy.plan(scene, ooi) for ooi in self.policy.ranking(scene)]
            pairs = [
                (plan, action)
                for plan in plans
                for action, primitive in (("grasp", plan.grasp), ("push", plan.push))
                if primitive is not None
            ]
            if pairs:
                plan, action = pairs[int(self.rng.integers(len(pairs)))]
                yield replace(plan, action=action)
        yield from self.policy.decisions(scene)


def behaviour_policy(cfg: Config) -> Policy:
    """What plays the episodes (``selection_data.behaviour``): ``heuristic``, the heuristic ranking and ASP with
    the setup's grasp and push policies (the demonstrator); ``setup``, the setup's own policy (with
    ``setup.asp=selection``, the selection network of ``selection.checkpoint``: a round of on-policy data)."""
    if cfg.selection_data.behaviour == "heuristic":
        return heuristic_policy(cfg)
    return make_policy(cfg)


def collect_shard(cfg: Config, folder: Path) -> Path:
    """Fill ``folder`` with shard ``selection_data.shard``'s ``selection_data.episodes`` episodes, resuming after
    those already written (each episode is seeded by (``selection_data.seed``, shard, index): the same shard gives
    the same data anywhere)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    data = cfg.selection_data
    todo = [i for i in range(data.episodes) if not (folder / f"{PREFIX}{data.shard:03d}_{i:05d}.npz").is_file()]
    if not todo:
        return folder
    world = make_world(cfg)
    policy = behaviour_policy(cfg)
    heuristic = HeuristicAsp(cfg.asp.grasp_threshold, cfg.asp.push_threshold)
    try:
        for index in todo:
            rng = np.random.default_rng([data.seed, data.shard, index])
            heap = int(rng.choice(list(data.heaps)))
            seed = draw_train_seed(rng)
            recorder = SelectionRecorder(heuristic)
            result = run_episode(
                world,
                ExploringPolicy(policy, data.epsilon, rng),
                seed,
                heap,
                cfg.setup.id,
                data.max_actions,
                cfg.perception.min_target_pixels,
                recorder=recorder,
            )
            write_part(folder / f"{PREFIX}{data.shard:03d}_{index:05d}.npz", recorder, result.record)
    finally:
        world.close()
    return folder


def find_parts(folders: list[Path | str]) -> list[Path]:
    """Every episode file below ``folders`` (shards, eval runs with ``eval.observations``, sweeps), each once."""
    return sorted({part.resolve() for folder in map(Path, folders) for part in folder.rglob(f"{PREFIX}*.npz")})

"""What a rollout saw, stored for the learned selection (setup 5): every step's observation of every visible
object, the heuristic ASP's choice on that same state, and the (object, action) pair executed.

A :class:`SelectionRecorder` rides along :func:`~mssearch.eval.rollout.play` (``eval.observations=true`` in any
``mssearch eval``, or the collection of ``mssearch train selection``, ``mssearch/rl/selection/data.py``). For each
observed scene it plans both primitives for every visible object, in the ranking's order (the policy's plans, cached:
what the policy decides is unchanged, so are the records), and stores per object the ASP's observation of paper §V-A
(``observe_plans``) and which primitives are feasible; and the pair the heuristic ASP would take there (the first
ranked object it does not skip, nor did its kinematic pre-check refuse on that state): the demonstration of DQfD,
and the per-decision comparison with the heuristic. A row whose scene saw no executed action (the last one of an
episode that ended for want of action) is kept with ``chosen`` -1, as the state the episode was truncated in.

One file per episode, ``selection_<name>.npz`` (written atomically: it exists whole or not at all), holding the rows
padded to the episode's most objects and the episode's record (its summary) as JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mssearch.config import ConfigError
from mssearch.eval.records import EpisodeRecord
from mssearch.eval.rollout import Policy
from mssearch.io import atomic_savez
from mssearch.perception.scene import SceneObservation
from mssearch.policies.hierarchy import Decision, HeuristicAsp
from mssearch.policies.learned.selection import PAIR_ACTIONS, observe_plans
from mssearch.seeds import Split, split_name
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
        ranked = policy.rank(scene)
        plans = [policy.plan(scene, ooi) for ooi in ranked]
        images, scalars = observe_plans(scene, plans)
        self._pending = {
            "oois": ranked,
            "plans": plans,
            "scene": scene,
            "refused": set(),
            "image": images.astype(np.float16),
            "scalars": scalars,
            "feasible": np.array([[p.offers(a) for a in PAIR_ACTIONS] for p in plans], bool).reshape(-1, 2),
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
            if action != "skip" and plan.offers(action) and pair_index(position, action) not in refused:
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


def write_part(path: Path, recorder: SelectionRecorder, record: EpisodeRecord) -> None:
    """One episode's rows and record (its summary: the record's fields but the actions and faults), atomically (a
    temporary file renamed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    summary = {key: value for key, value in record.to_dict().items() if key not in ("actions", "faults")}
    summary["stop"] = recorder.stop or record.stop
    atomic_savez(path, **recorder.arrays(), record=np.array(json.dumps(summary)))


def find_parts(folders: list[Path | str]) -> list[Path]:
    """Every episode file below ``folders`` (shards, eval runs with ``eval.observations``, sweeps), each once."""
    return sorted({part.resolve() for folder in map(Path, folders) for part in folder.rglob(f"{PREFIX}*.npz")})


def load_episodes(folders: list[Path | str]) -> list[dict]:
    """Every stored episode below ``folders``: its arrays and its record. These are training data, so an episode of
    any other split than train is a one-line :class:`ConfigError` naming its file (a policy trained on validation
    or test heaps could not be judged on them)."""
    episodes = []
    for part in find_parts(folders):
        with np.load(part) as data:
            episode = {key: data[key] for key in data.files if key != "record"}
            episode["record"] = json.loads(str(data["record"]))
        seed = int(episode["record"]["seed"])
        split = split_name(seed, episode["record"].get("split"))
        if split != Split.train.value:
            raise ConfigError(
                f"{part} is an episode of the {split} split (seed {seed}); training learns from train-split "
                "episodes only (store them with eval.split=train)"
            )
        if len(episode["chosen"]):
            episodes.append(episode)
    return episodes

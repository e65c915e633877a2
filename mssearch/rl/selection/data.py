"""Episodes for the learned selection (setup 5): :func:`collect_shard` plays shard ``selection_data.shard``'s
episodes on train seeds with the behaviour policy and epsilon-exploration (:class:`ExploringPolicy`), each stored
by the recorder of ``mssearch/eval/observations.py``, resuming after the episodes already written.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np

from mssearch.eval.observations import PREFIX, SelectionRecorder, write_part
from mssearch.eval.rollout import Policy, run_episode
from mssearch.perception.scene import SceneObservation
from mssearch.policies.hierarchy import PRIMITIVES, Decision
from mssearch.policies.setups import heuristic_asp, heuristic_policy, make_policy
from mssearch.seeds import draw_train_seed
from mssearch.sim.factory import make_world
from mssearch.spec import Experiment


class ExploringPolicy:
    """``policy`` with epsilon-exploration: at each step, with probability ``epsilon``, a uniformly drawn feasible
    (object, action) pair is tried first, then the policy's own decisions."""

    def __init__(self, policy: Policy, epsilon: float, rng: np.random.Generator) -> None:
        self.policy, self.epsilon, self.rng = policy, epsilon, rng

    @property
    def repeat_guard(self):  # noqa: ANN201 - the wrapped policy's
        return self.policy.repeat_guard

    def rank(self, scene: SceneObservation) -> list[int]:
        return self.policy.rank(scene)

    def plan(self, scene: SceneObservation, ooi: int) -> Decision:
        return self.policy.plan(scene, ooi)

    def begin_episode(self, seed: int | None) -> None:
        self.policy.begin_episode(seed)

    def executed(self, decision: Decision, before: SceneObservation, after: SceneObservation) -> None:
        self.policy.executed(decision, before, after)

    def decisions(self, scene: SceneObservation) -> Iterator[Decision]:
        if self.epsilon > 0 and self.rng.random() < self.epsilon:
            plans = [self.policy.plan(scene, ooi) for ooi in self.policy.rank(scene)]
            pairs = [(plan, action) for plan in plans for action in PRIMITIVES if plan.offers(action)]
            if pairs:
                plan, action = pairs[int(self.rng.integers(len(pairs)))]
                yield replace(plan, action=action)
        yield from self.policy.decisions(scene)


def behaviour_policy(spec: Experiment) -> Policy:
    """What plays the episodes (``selection_data.behaviour``): ``heuristic``, the heuristic ranking and ASP with
    the setup's grasp and push policies (the demonstrator); ``setup``, the setup's own policy (with
    ``asp=selection``, the selection network of ``selection.checkpoint``: a round of on-policy data)."""
    if spec.selection_data.behaviour == "heuristic":
        return heuristic_policy(spec.setup)
    return make_policy(spec.setup)


def collect_shard(spec: Experiment, folder: Path) -> Path:
    """Fill ``folder`` with shard ``selection_data.shard``'s ``selection_data.episodes`` episodes, resuming after
    those already written (each episode is seeded by (``selection_data.seed``, shard, index): the same shard gives
    the same data anywhere)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    data = spec.selection_data
    todo = [i for i in range(data.episodes) if not (folder / f"{PREFIX}{data.shard:03d}_{i:05d}.npz").is_file()]
    if not todo:
        return folder
    world = make_world(spec.world)
    policy = behaviour_policy(spec)
    heuristic = heuristic_asp(spec.setup.heuristic)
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
                spec.setup.id,
                data.max_actions,
                spec.world.min_target_pixels,
                recorder=recorder,
            )
            write_part(folder / f"{PREFIX}{data.shard:03d}_{index:05d}.npz", recorder, result.record)
    finally:
        world.close()
    return folder

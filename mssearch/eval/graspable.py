"""How graspable each kind is alone: each kind of the object set on the empty bin's floor, dropped ``drops`` times
from a random orientation (drop i: seed ``GRASPABLE_SEED`` + i), observed, planned by the grasp planner and
grasped in physics. A kind that rarely rests in a pose the Panda's top-down grasp can take is a target no policy
retrieves often; in a heap its neighbours can also prop it into a graspable pose (or block the hand), so this is a
property of the kind, not a bound. ``python scripts/graspable.py [overrides]`` prints the table."""

from __future__ import annotations

import numpy as np
import pandas as pd

from mssearch.perception.scene import observe
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.sim import primitives
from mssearch.sim.factory import make_world
from mssearch.sim.objects import ObjectKind, UrdfKind
from mssearch.sim.world import World, random_quaternion
from mssearch.spec import Experiment

GRASPABLE_SEED = 10_000  # in the train split


def drop_alone(world: World, kind: ObjectKind | UrdfKind, index: int) -> None:
    """Drop ``kind`` alone into the empty bin: from 0.2 m above the floor, within 5 cm of the bin's centre, at a
    random orientation (seed ``GRASPABLE_SEED`` + ``index``), and let it settle."""
    rng = np.random.default_rng(GRASPABLE_SEED + index)
    centre = world.bin.inner.centre
    offset = rng.uniform(-0.05, 0.05, size=2)
    drop = [float(centre[0] + offset[0]), float(centre[1] + offset[1]), world.bin.floor_top + 0.2]
    world.arrange([(kind, drop, random_quaternion(rng))])


def graspable(spec: Experiment, drops: int) -> pd.DataFrame:
    """One row per kind: ``planned``, ``lifted`` and ``delivered`` counts of ``drops`` drops by the analytic
    planner (at the setup's ``grasp`` settings), and whether the kind may be the target."""
    world = make_world(spec.world)
    planner = AntipodalGraspPlanner(spec.setup.section("grasp"))
    rows = []
    try:
        for kind in world.object_set.kinds:
            planned = lifted = delivered = 0
            for index in range(drops):
                drop_alone(world, kind, index)
                plan = planner.plan(observe(world, world.render(), spec.world.min_target_pixels), world.target)
                if plan is None:
                    continue
                planned += 1
                outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
                lifted += bool(outcome.lifted)
                delivered += bool(outcome.delivered)  # alone in the bin, what was held is the target
            rows.append(
                {
                    "kind": kind.name,
                    "drops": drops,
                    "planned": planned,
                    "lifted": lifted,
                    "delivered": delivered,
                    "target": world.object_set.may_be_target(kind),
                }
            )
    finally:
        world.close()
    return pd.DataFrame(rows)

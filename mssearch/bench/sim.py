"""Suite ``sim``: heap build + settle seconds (10 and 20 objects), render ms at 640x480 and 320x240, physics step
ms with 20 objects, and push / grasp wall seconds on 20-object heaps (one observation included), with the default
shortcuts (kinematic transit and carry) and with everything in physics, on the same heaps and the same planned
primitives so that their outcomes can be compared."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
import pandas as pd

from mssearch.bench.common import BENCH_SEED, Row, median_seconds
from mssearch.sim import primitives
from mssearch.sim.factory import make_world, object_set_for
from mssearch.sim.objects import ObjectKind
from mssearch.sim.oracle import ground_truth_grasp
from mssearch.sim.world import World
from mssearch.spec import Experiment


def _push_from_behind(world: World, body: int) -> tuple[np.ndarray, float, float]:
    """A push of ``body`` towards the bin's centre, started 2 cm behind it, with the hand's broad side."""
    position, _ = world.pose(body)
    low, high = world.aabb(body)
    centre = world.bin.inner.centre
    offset = centre - position[:2]
    direction = math.atan2(offset[1], offset[0]) if np.linalg.norm(offset) > 0.02 else 0.0
    heading = np.array([math.cos(direction), math.sin(direction)])
    reach = float(np.max(np.abs((high - low)[:2]))) / 2.0 + 0.02
    start = np.array([*(position[:2] - heading * reach), max(world.bin.floor_top + 0.025, float(position[2]))])
    return start, direction, direction + math.pi / 2


def _measure_primitives(world: World, kind: str, heap: int, repeats: int) -> list[dict]:
    """Run ``repeats`` pushes or grasps, one per 20-object heap (seeds BENCH_SEED + i), an observation after each."""
    records = []
    kinds = {k.name: k for k in world.object_set.kinds}
    for index in range(repeats):
        world.new_trial(BENCH_SEED + index, heap)
        # Top first: what a heap offers first, and a push that does not start inside other objects.
        ordered = sorted(world.objects_in_bin(), key=lambda b: -world.aabb(b)[1][2])
        if kind == "push":
            body = ordered[0]
            start_position, _ = world.pose(body)
            clock = time.perf_counter()
            outcome = primitives.push(world, *_push_from_behind(world, body))
        else:
            plans = (
                (b, ground_truth_grasp(world, b, kinds[world.objects[b]]))
                for b in ordered
                if isinstance(kinds[world.objects[b]], ObjectKind)
            )
            body, plan = next(((b, plan) for b, plan in plans if plan is not None), (-1, None))
            if plan is None:
                continue
            start_position, _ = world.pose(body)
            clock = time.perf_counter()
            outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
        world.render()
        wall = time.perf_counter() - clock
        moved = float(np.linalg.norm(world.pose(body)[0][:2] - start_position[:2]))
        records.append({**outcome.to_dict(), "wall_with_observation_s": wall, "moved_m": moved})
    return records


def _summarise(name: str, records: list[dict]) -> list[Row]:
    if not records:
        return [Row(f"{name} wall s", float("nan"), "s", "no feasible primitive found")]
    frame = pd.DataFrame(records)
    executed = frame[frame["executed"]]
    rows = [
        Row(
            f"{name} wall s (median, observation included)",
            float(frame["wall_with_observation_s"].median()),
            "s",
            f"n={len(frame)}, executed {len(executed)}/{len(frame)}",
        )
    ]
    if name.startswith("push"):
        rows.append(
            Row(
                f"{name} object displacement (median)",
                float(executed["moved_m"].median()) if len(executed) else float("nan"),
                "m",
                f"bin collisions {int(frame['bin_collision'].sum())}",
            )
        )
    else:
        rows.append(
            Row(
                f"{name} lifted and delivered",
                float(frame["delivered"].mean()),
                "share",
                f"lifted {int(frame['lifted'].sum())}/{len(frame)}",
            )
        )
    rows.append(Row(f"{name} sim steps (median)", float(frame["sim_steps"].median()), "steps"))
    return rows


def bench_sim(spec: Experiment) -> list[Row]:
    """The ``sim`` suite; see the module docstring."""
    rows: list[Row] = []
    object_set = object_set_for(spec.world)
    world = make_world(spec.world, object_set)
    try:
        for heap in (10, 20):
            seconds = [world.new_trial(BENCH_SEED + seed, heap).build_seconds for seed in range(5)]
            rows.append(Row(f"heap build + settle, {heap} objects", float(np.median(seconds)), "s", "median of 5"))
        world.new_trial(BENCH_SEED, 20)
        rows.append(
            Row(
                "physics step, 20 objects",
                1000 * median_seconds(world.step, 240),
                "ms",
                f"{world.config.action_solver_iterations} solver iterations",
            )
        )
    finally:
        world.close()
    for width, height in ((640, 480), (320, 240)):
        sized = replace(spec.world, cell=spec.world.cell.with_camera(width, height))
        world = make_world(sized, object_set)
        try:
            world.new_trial(BENCH_SEED, 20)
            rows.append(Row(f"render {width}x{height}", 1000 * median_seconds(world.render, 10), "ms", "median of 10"))
        finally:
            world.close()
    for label, kinematic in (("", True), (" all-physics", False)):
        cell = replace(spec.world.cell, kinematic_transit=kinematic, kinematic_carry=kinematic)
        world = make_world(replace(spec.world, cell=cell), object_set)
        try:
            for primitive in ("push", "grasp"):
                records = _measure_primitives(world, primitive, 20, spec.bench.repeats)
                rows += _summarise(f"{primitive}{label}, 20 objects", records)
        finally:
            world.close()
    return rows

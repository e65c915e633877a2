"""Suite ``profile``: where an episode's wall time goes, per setup (``bench.profile_setups``, default 1, 2 and 5),
on ``bench.profile_heaps`` bench heaps of 20 objects (train-split seeds).

Each setup's episodes run under ``cProfile``; the physics steps come from the world's step ledger
(``World.ledger``: steps and seconds per primitive phase, ``push.line``, ``grasp.lift``, ...), the rest from the
profile's cumulative times of the functions that do it: rendering, perception, each planner's ``plan`` (one call
per object planned; the learned grasp plug-in's rows include the analytic plans it asks for, the selection's
scoring is one call per decision), IK, the kinematic collision queries, heap building, and writing a record.
Figures are per executed action unless the row says otherwise; the profiler's own overhead inflates the
Python-heavy rows a little (the ``unprofiled`` row is the same episodes' wall time per action from their records,
run without it).
"""

from __future__ import annotations

import cProfile
import pstats
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from mssearch.bench.common import BENCH_SEED, Row
from mssearch.eval.evaluator import EpisodeRunner
from mssearch.eval.records import RecordWriter
from mssearch.perception.scene import observe
from mssearch.policies.fsp import FreeSpacePushPolicy
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.policies.learned.grasp import LearnedGraspPolicy
from mssearch.policies.learned.push import LearnedPushPolicy
from mssearch.policies.learned.selection import LearnedSelection
from mssearch.sim.camera import Camera
from mssearch.sim.panda import Panda
from mssearch.sim.primitives import Motion
from mssearch.sim.world import World
from mssearch.spec import Experiment

# What the rows name, and the functions whose cumulative time they are (a function absent from a run counts 0).
TIMED: dict[str, tuple[Callable, ...]] = {
    "rendering": (Camera.render,),
    "perception (masks, ranking inputs)": (observe,),
    "IK (the twin's solves, every 8 control steps and in the checks)": (Panda.inverse_kinematics,),
    "kinematic collision queries (transit, descent scan, contact checks)": (Motion.touching, Motion.free),
    "heap building and settling": (World.new_trial,),
}
PLANNERS: dict[str, Callable] = {
    "analytic grasp planning": AntipodalGraspPlanner.plan,
    "learned grasp planning": LearnedGraspPolicy.plan,
    "FSP planning": FreeSpacePushPolicy.plan,
    "learned push planning": LearnedPushPolicy.plan,
    "learned selection scoring": LearnedSelection.values,
}


def _key(function: Callable) -> tuple[str, int, str]:
    code = function.__code__
    return code.co_filename, code.co_firstlineno, code.co_name


def _cumulative(stats: pstats.Stats, function: Callable) -> tuple[int, float]:
    """(calls, cumulative seconds) of ``function`` in ``stats``."""
    entry = stats.stats.get(_key(function))  # type: ignore[attr-defined]
    return (0, 0.0) if entry is None else (int(entry[1]), float(entry[3]))


def setup_experiment(spec: Experiment, setup: int) -> Experiment:
    """``spec`` with the setup preset ``conf/setup/<setup>.yaml`` (the same file ``setup=N`` composes), heaps of
    20."""
    return replace(spec, setup=spec.setups[setup], heap=20)


def profile_setup(spec: Experiment, setup: int, heaps: int) -> list[Row]:
    """The rows of one setup: its episodes profiled, then run again without the profiler for the wall time."""
    run = setup_experiment(spec, setup)
    seeds = [BENCH_SEED + index for index in range(heaps)]
    with tempfile.TemporaryDirectory() as folder:
        runner = EpisodeRunner(run, Path(folder))
        try:
            records = [runner.run(seed) for seed in seeds]  # unprofiled: the wall time per action as records say
            runner.world.ledger.clear()
            profiler = cProfile.Profile()
            clock = time.perf_counter()
            profiler.enable()
            profiled = [runner.run(seed) for seed in seeds]
            with RecordWriter(Path(folder) / "episodes.jsonl") as writer:
                for record in profiled:
                    writer.write(record)
            profiler.disable()
            wall = time.perf_counter() - clock
            ledger = runner.world.ledger
        finally:
            runner.close()
    stats = pstats.Stats(profiler)
    actions = sum(record.n_actions for record in profiled)
    per = max(1, actions)
    label = f"setup {setup}"
    grasps = sum(action.type == "grasp" for record in profiled for action in record.actions)
    kinds = f"{grasps} grasps, {actions - grasps} pushes"
    rows = [
        Row(
            f"{label}: wall s per executed action (unprofiled)",
            sum(r.wall_s for r in records) / max(1, sum(r.n_actions for r in records)),
            "s",
            f"{len(seeds)} heap(s) of 20, {actions} actions ({kinds})",
        ),
        Row(f"{label}: wall s per executed action (profiled)", wall / per, "s", "everything below is a part of it"),
        Row(
            f"{label}: physics steps per action",
            sum(ledger.steps.values()) / per,
            "steps",
            f"{1000 * sum(ledger.seconds.values()) / per:.0f} ms per action",
        ),
    ]
    for phase, steps in sorted(ledger.steps.items(), key=lambda item: -ledger.seconds[item[0]]):
        seconds = ledger.seconds[phase]
        rows.append(
            Row(
                f"{label}: physics {phase}",
                1000 * seconds / per,
                "ms/action",
                f"{steps / per:.0f} steps per action, {1000 * seconds / max(1, steps):.2f} ms per step",
            )
        )
    for name, functions in TIMED.items():
        calls, seconds = 0, 0.0
        for function in functions:
            found = _cumulative(stats, function)
            calls, seconds = calls + found[0], seconds + found[1]
        rows.append(Row(f"{label}: {name}", 1000 * seconds / per, "ms/action", f"{calls} calls"))
    for name, function in PLANNERS.items():
        calls, seconds = _cumulative(stats, function)
        if calls:
            rows.append(
                Row(
                    f"{label}: {name}",
                    1000 * seconds / per,
                    "ms/action",
                    f"{1000 * seconds / calls:.1f} ms per call, {calls / per:.1f} calls per action",
                )
            )
    calls, seconds = _cumulative(stats, RecordWriter.write)
    rows.append(Row(f"{label}: writing the records", 1000 * seconds / per, "ms/action", f"{calls} records"))
    return rows


def bench_profile(spec: Experiment) -> list[Row]:
    """The ``profile`` suite; see the module docstring."""
    rows: list[Row] = []
    for setup in spec.bench.profile_setups:
        rows += profile_setup(spec, int(setup), spec.bench.profile_heaps)
    return rows

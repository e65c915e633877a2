"""Suite ``policies``: planning ms of the grasp planner and the FSP for every visible object of 20-object heaps,
and setup-1 rollouts on 20-object heaps: wall seconds per executed action and episodes per hour with 1 and with 2
workers (the same ``bench.episodes`` seeds; 0: no rollouts)."""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from mssearch.bench.common import BENCH_SEED, Row
from mssearch.config import FspConfig, GraspConfig, LearnedGraspConfig
from mssearch.eval.evaluator import evaluate
from mssearch.eval.records import read_records
from mssearch.perception.scene import observe
from mssearch.policies.fsp import FreeSpacePushPolicy
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.policies.learned.checkpoints import GRASP_FILE, GRASP_KIND, shipped
from mssearch.policies.learned.grasp import LearnedGraspPolicy
from mssearch.policies.learned.networks import GraspQualityNetwork
from mssearch.sim.factory import make_world
from mssearch.spec import Experiment


def bench_policies(spec: Experiment) -> list[Row]:
    """The ``policies`` suite; see the module docstring. The planners at the setup's settings where it has them,
    else at their defaults."""
    rows: list[Row] = []
    world = make_world(spec.world)
    sections = {name: part for component in spec.setup.components for name, part in component.sections.items()}
    grasp = sections.get("grasp", GraspConfig())
    samples = sections.get("learned_grasp", LearnedGraspConfig())
    grasp_planner, push_policy = AntipodalGraspPlanner(grasp), FreeSpacePushPolicy(sections.get("fsp", FspConfig()))
    timings: dict[str, list[float]] = {"grasp": [], "learned_grasp": [], "fsp": []}
    feasible = {"grasp": 0, "learned_grasp": 0, "fsp": 0}
    # The learned grasp plug-in with learned_grasp.checkpoint, else the shipped network (its cost depends on the
    # weights: the float32 screen rescores in float64 only the candidates near its best, and an untrained
    # network's logits all lie near 0); an untrained one where none ships.
    folder = tempfile.TemporaryDirectory()
    given = Path(samples.checkpoint) if samples.checkpoint else None
    path = given or shipped(GRASP_FILE) or Path(folder.name) / "grasp_policy.pt"
    if not path.is_file():
        torch.save({"kind": GRASP_KIND, "network": GraspQualityNetwork().state_dict()}, path)
    learned = LearnedGraspPolicy(path, grasp, samples.samples, samples.planned, samples.reach)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for index in range(spec.bench.repeats):
            world.new_trial(BENCH_SEED + index, 20)
            scene = observe(world, world.render(), spec.world.min_target_pixels)
            for ooi in scene.masks:
                for name, policy in (("grasp", grasp_planner), ("learned_grasp", learned), ("fsp", push_policy)):
                    start = time.perf_counter()
                    plan = policy.plan(scene, ooi)
                    timings[name].append(1000 * (time.perf_counter() - start))
                    feasible[name] += plan is not None
    finally:
        world.close()
        folder.cleanup()
        torch.set_num_threads(threads)
    labels = (
        ("grasp", "grasp planning"),
        (
            "learned_grasp",
            f"learned grasp planning ({samples.samples} samples + {samples.planned} planned"
            + (f" + {learned.tilted} tilted" if learned.tilted else "")
            + (f", reach checked on up to {learned.reach}" if learned.reach else "")
            + ", 1 thread)",
        ),
        ("fsp", "FSP planning"),
    )
    for name, label in labels:
        values = timings[name]
        rows.append(
            Row(
                f"{label} per object, 20 objects (median)",
                float(np.median(values)),
                "ms",
                f"p95 {np.percentile(values, 95):.1f} ms, n={len(values)}, feasible {feasible[name]}",
            )
        )
    if spec.bench.episodes == 0:  # planning rows only (an empty eval.seeds would mean the split's first heaps)
        return rows
    per_hour = {}
    with tempfile.TemporaryDirectory() as folder:
        for workers in (1, 2):
            seeds = tuple(BENCH_SEED + index for index in range(spec.bench.episodes))
            run = replace(spec, heap=20, seeds=seeds, eval=replace(spec.eval, workers=workers, progress=False))
            start = time.perf_counter()
            evaluate(run, Path(folder) / f"workers{workers}")
            seconds = time.perf_counter() - start
            per_hour[workers] = 3600.0 * spec.bench.episodes / seconds
            records = read_records(Path(folder) / f"workers{workers}" / "episodes.jsonl")
            actions = [action for record in records for action in record.actions]
            rows.append(
                Row(
                    f"setup-1 episodes per hour, 20 objects, {workers} worker(s)",
                    per_hour[workers],
                    "episodes/h",
                    f"{spec.bench.episodes} episodes in {seconds:.1f} s, worker start included",
                )
            )
            if workers == 1 and actions:
                wall = sum(record.wall_s for record in records)
                rows.append(
                    Row(
                        "setup-1 wall s per executed action, 20 objects",
                        wall / len(actions),
                        "s",
                        f"{len(actions)} actions; planning, execution, observation and heap building",
                    )
                )
    rows.append(Row("speed-up of 2 workers over 1", per_hour[2] / per_hour[1], "x"))
    return rows

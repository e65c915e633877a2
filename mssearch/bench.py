"""``mssearch bench``: speed figures of the simulation, printed as a table and saved as JSON.

Suite ``policies`` (issue 3): see :func:`bench_policies`. Suites ``push``, ``push_reward``, ``asp`` (issues 4,
5) and ``sweep`` (issue 6): see their functions. Two suites measure quality, not speed:
``push_reward`` (the push policies' mean reward per push on the fixed evaluation heaps) and ``graspable`` (how
often the grasp planner and the physics deliver each kind of the object set alone in the bin).

Suite ``sim`` (issue 2): heap build + settle seconds (10 and 20 objects), render ms at 640x480 and 320x240,
physics step ms with 20 objects, and push / grasp wall seconds on 20-object heaps (one observation included),
with the default shortcuts (kinematic transit and carry) and with everything in physics, on the same heaps
and the same planned primitives so that their outcomes can be compared.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mssearch.config import ConfigError
from mssearch.io import atomic_write_text, output_dir
from mssearch.sim import primitives
from mssearch.sim.factory import make_world, object_set_for
from mssearch.sim.objects import ObjectKind, UrdfKind
from mssearch.sim.oracle import ground_truth_grasp
from mssearch.sim.world import World, random_quaternion

BENCH_SEED = 10_000


@dataclass
class Row:
    """One benchmark figure: what, its median value and unit, and how it was measured."""

    metric: str
    value: float
    unit: str
    detail: str = ""


def _median_seconds(function: Callable[[], Any], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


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


def bench_sim(cfg: Any) -> list[Row]:
    """The ``sim`` suite; see the module docstring."""
    rows: list[Row] = []
    object_set = object_set_for(cfg)
    world = make_world(cfg, object_set)
    try:
        for heap in (10, 20):
            seconds = [world.new_trial(BENCH_SEED + seed, heap).build_seconds for seed in range(5)]
            rows.append(Row(f"heap build + settle, {heap} objects", float(np.median(seconds)), "s", "median of 5"))
        world.new_trial(BENCH_SEED, 20)
        rows.append(
            Row(
                "physics step, 20 objects",
                1000 * _median_seconds(world.step, 240),
                "ms",
                f"{world.config.action_solver_iterations} solver iterations",
            )
        )
    finally:
        world.close()
    for width, height in ((640, 480), (320, 240)):
        sized = copy.deepcopy(cfg)
        sized.sim.camera.width, sized.sim.camera.height = width, height
        world = make_world(sized, object_set)
        try:
            world.new_trial(BENCH_SEED, 20)
            rows.append(Row(f"render {width}x{height}", 1000 * _median_seconds(world.render, 10), "ms", "median of 10"))
        finally:
            world.close()
    for label, kinematic in (("", True), (" all-physics", False)):
        sized = copy.deepcopy(cfg)
        sized.sim.kinematic_transit = kinematic
        sized.sim.kinematic_carry = kinematic
        world = make_world(sized, object_set)
        try:
            for primitive in ("push", "grasp"):
                records = _measure_primitives(world, primitive, 20, cfg.bench.repeats)
                rows += _summarise(f"{primitive}{label}, 20 objects", records)
        finally:
            world.close()
    return rows


def bench_policies(cfg: Any) -> list[Row]:
    """The ``policies`` suite (issue 3): planning ms of the grasp planner and the FSP for every visible object
    of 20-object heaps, and setup-1 rollouts on 20-object heaps: wall seconds per executed action and episodes
    per hour with 1 and with 2 workers (the same seeds)."""
    from mssearch.eval.evaluator import evaluate
    from mssearch.eval.records import read_records
    from mssearch.perception.scene import observe
    from mssearch.policies.fsp import FreeSpacePushPolicy
    from mssearch.policies.grasp import AntipodalGraspPlanner

    rows: list[Row] = []
    world = make_world(cfg)
    grasp_planner, push_policy = AntipodalGraspPlanner(cfg.grasp), FreeSpacePushPolicy(cfg.fsp)
    timings: dict[str, list[float]] = {"grasp": [], "fsp": []}
    feasible = {"grasp": 0, "fsp": 0}
    try:
        for index in range(cfg.bench.repeats):
            world.new_trial(BENCH_SEED + index, 20)
            scene = observe(world, world.render(), cfg.perception.min_target_pixels)
            for ooi in scene.masks:
                for name, policy in (("grasp", grasp_planner), ("fsp", push_policy)):
                    start = time.perf_counter()
                    plan = policy.plan(scene, ooi)
                    timings[name].append(1000 * (time.perf_counter() - start))
                    feasible[name] += plan is not None
    finally:
        world.close()
    for name, label in (("grasp", "grasp planning"), ("fsp", "FSP planning")):
        values = timings[name]
        rows.append(
            Row(
                f"{label} per object, 20 objects (median)",
                float(np.median(values)),
                "ms",
                f"p95 {np.percentile(values, 95):.1f} ms, n={len(values)}, feasible {feasible[name]}",
            )
        )
    per_hour = {}
    with tempfile.TemporaryDirectory() as folder:
        for workers in (1, 2):
            run = copy.deepcopy(cfg)
            run.heap, run.eval.workers, run.eval.progress = 20, workers, False
            run.eval.seeds = [BENCH_SEED + index for index in range(cfg.bench.episodes)]
            start = time.perf_counter()
            evaluate(run, Path(folder) / f"workers{workers}")
            seconds = time.perf_counter() - start
            per_hour[workers] = 3600.0 * cfg.bench.episodes / seconds
            records = read_records(Path(folder) / f"workers{workers}" / "episodes.jsonl")
            actions = [action for record in records for action in record["actions"]]
            rows.append(
                Row(
                    f"setup-1 episodes per hour, 20 objects, {workers} worker(s)",
                    per_hour[workers],
                    "episodes/h",
                    f"{cfg.bench.episodes} episodes in {seconds:.1f} s, worker start included",
                )
            )
            if workers == 1 and actions:
                wall = sum(record["wall_s"] for record in records)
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


def bench_push(cfg: Any) -> list[Row]:
    """The ``push`` suite (issue 4): push-env steps/s with 1 and 2 workers (random actions, TorchRL
    ParallelEnv for 2), SAC update ms at batch 256, learned-push planning ms, and the paper's budget projected."""
    import functools

    import torch
    from omegaconf import OmegaConf
    from torchrl.data import Bounded, LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.envs import ParallelEnv
    from torchrl.objectives import SoftUpdate

    from mssearch.perception.scene import observe
    from mssearch.policies.learned_push import LearnedPushPolicy
    from mssearch.rl.sac import export_policy, make_env, make_loss, make_modules, random_transitions, update
    from mssearch.rl.symmetry import D4Augmentation

    rows: list[Row] = []
    config = OmegaConf.to_container(cfg, resolve=True)
    steps = cfg.bench.repeats * 3
    rates = {}
    for workers in (1, 2):
        fns = [functools.partial(make_env, config, BENCH_SEED + index) for index in range(workers)]
        env = fns[0]() if workers == 1 else ParallelEnv(workers, fns)
        try:
            env.rollout(2, break_when_any_done=False)
            start = time.perf_counter()
            env.rollout(steps, break_when_any_done=False)
            rates[workers] = steps * workers / (time.perf_counter() - start)
        finally:
            env.close()
        rows.append(
            Row(
                f"push env steps/s, {workers} worker(s)",
                rates[workers],
                "steps/s",
                f"random actions{', wall-projected' if cfg.train.wall_projection else ''}, heap {cfg.push_env.heap}, "
                f"{cfg.push_env.width}x{cfg.push_env.height}",
            )
        )
    modules = make_modules(Bounded(low=-1.0, high=1.0, shape=(6,)))
    loss = make_loss(modules, cfg)
    optimizer = torch.optim.Adam(list(modules["encoder"].parameters()) + list(loss.parameters()), lr=3e-4)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(2048), batch_size=256)
    buffer.extend(random_transitions(2048))
    updater = SoftUpdate(loss, tau=0.005)
    update_ms = 1000 * _median_seconds(
        lambda: update(buffer, modules, loss, optimizer, updater, torch.device("cpu"), 0.005), 20
    )
    rows.append(Row("SAC update, batch 256", update_ms, "ms", f"{torch.get_num_threads()} torch threads"))
    buffer.append_transform(D4Augmentation())
    augmented_ms = 1000 * _median_seconds(
        lambda: update(buffer, modules, loss, optimizer, updater, torch.device("cpu"), 0.005), 20
    )
    rows.append(
        Row("SAC update, batch 256, train.symmetry", augmented_ms, "ms", "the D4 augmentation of each sample included")
    )
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "push_policy.pt"
        # Trained as train push is configured (by default with the wall projection, whose pushes into a wall the
        # plug-in projects): the planning measured is that of such a policy.
        export_policy(modules, loss, path, {"config": {"train": {"wall_projection": bool(cfg.train.wall_projection)}}})
        policy = LearnedPushPolicy(path, cfg.push_env.height_scale, cfg.fsp.distance, cfg.sim.transit_height)
        world = make_world(cfg)
        try:
            world.new_trial(BENCH_SEED, 20)
            scene = observe(world, world.render(), cfg.perception.min_target_pixels)
            torch.set_num_threads(1)
            for ooi in scene.masks:  # warm-up: the first calls of a fresh process are slower
                policy.plan(scene, ooi)
            times = []
            # Ten passes over every visible object: on this shared 2-core machine a median of fewer samples moved
            # by a third between runs of the same code.
            for ooi in list(scene.masks) * 10:
                start = time.perf_counter()
                policy.plan(scene, ooi)
                times.append(1000 * (time.perf_counter() - start))
        finally:
            world.close()
    rows.append(
        Row(
            "learned push planning per push, 1 thread",
            float(np.median(times)),
            "ms",
            f"p95 {np.percentile(times, 95):.2f} ms, n={len(times)}",
        )
    )
    budget = cfg.train.episodes * cfg.push_env.pushes
    # The first train.init_random_steps steps collect without updates; each later one runs updates_per_step.
    updated = max(0, budget - cfg.train.init_random_steps)
    step_ms = augmented_ms if cfg.train.symmetry else update_ms
    seconds = budget / rates[2] + updated * cfg.train.updates_per_step * step_ms / 1000.0
    rows.append(
        Row(
            "paper budget (12k episodes x 5 pushes, 5 updates/step), 2 workers",
            seconds / 3600.0,
            "hours",
            f"{budget} steps at 1/{rates[2]:.2f} s + {updated} x {cfg.train.updates_per_step} x {step_ms:.0f} ms",
        )
    )
    return rows


def bench_push_reward(cfg: Any) -> list[Row]:
    """The ``push_reward`` suite (issue 4): mean free-space reward per push (paper Eq. 1, cm) of the learned push
    policy (``push.checkpoint``, else the shipped one; its wall fallback on with ``push.samples`` draws, 16 when
    that is 0) beside its baselines on the first ``bench.push_heaps``
    evaluation heaps of ``mssearch/Push-v0`` (mssearch/rl/push_eval.py:compare)."""
    from mssearch.policies import shipped
    from mssearch.policies.learned_push import FALLBACK_SAMPLES, LearnedPushPolicy
    from mssearch.rl.push_env import PushEnv
    from mssearch.rl.push_eval import compare

    path = shipped.resolve(cfg.push.checkpoint, shipped.PUSH_FILE)
    if path is None:
        raise ConfigError("bench push_reward needs push.checkpoint=PATH (this installation ships no push policy)")
    policy = LearnedPushPolicy(
        path, cfg.push_env.height_scale, cfg.fsp.distance, cfg.sim.transit_height, cfg.push.samples or FALLBACK_SAMPLES
    )
    env = PushEnv(cfg)
    try:
        table = compare(env, policy, cfg.bench.push_heaps)
    finally:
        env.close()
    return [
        Row(
            f"reward per push: {row.policy}",
            row.reward_per_push,
            "cm/push",
            f"+- {row.stderr:.3f} (s.e.), {row.executed:.0%} of {row.pushes} executed, {row.heaps} heaps",
        )
        for row in table.itertuples()
    ]


def drop_alone(world: World, kind: ObjectKind | UrdfKind, index: int) -> None:
    """Drop ``kind`` alone into the empty bin as the graspable suite's drop ``index`` does: from 0.2 m above the
    floor, within 5 cm of the bin's centre, at a random orientation (seed BENCH_SEED + index), and let it settle."""
    rng = np.random.default_rng(BENCH_SEED + index)
    centre = world.bin.inner.centre
    offset = rng.uniform(-0.05, 0.05, size=2)
    drop = [float(centre[0] + offset[0]), float(centre[1] + offset[1]), world.bin.floor_top + 0.2]
    world.arrange([(kind, drop, random_quaternion(rng))])


def bench_graspable(cfg: Any) -> list[Row]:
    """The ``graspable`` suite: each kind of the object set (``objects``) alone on the empty bin's floor, dropped
    ``bench.repeats`` times from a random orientation (drop i: seed BENCH_SEED + i), observed, planned by the grasp
    planner (``grasp``) and grasped in physics. One row per kind: the share of drops whose target was lifted and
    delivered to the drop region, with how often a grasp was planned and lifted. A kind that rarely rests in a pose
    the Panda's top-down grasp can take is a target no policy retrieves often; in a heap its neighbours can also
    prop it into a graspable pose (or block the hand), so this is a property of the kind, not a bound."""
    from mssearch.perception.scene import observe
    from mssearch.policies.grasp import AntipodalGraspPlanner

    world = make_world(cfg)
    planner = AntipodalGraspPlanner(cfg.grasp)
    rows = []
    try:
        for kind in world.object_set.kinds:
            planned = lifted = delivered = 0
            for index in range(cfg.bench.repeats):
                drop_alone(world, kind, index)
                plan = planner.plan(observe(world, world.render(), cfg.perception.min_target_pixels), world.target)
                if plan is None:
                    continue
                planned += 1
                outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
                lifted += bool(outcome.lifted)
                delivered += bool(outcome.delivered)  # alone in the bin, what was held is the target
            target = "" if world.object_set.may_be_target(kind) else ", not a target"
            rows.append(
                Row(
                    f"alone in the bin: {kind.name}",
                    delivered / cfg.bench.repeats,
                    "delivered",
                    f"planned {planned}/{cfg.bench.repeats}, lifted {lifted}/{cfg.bench.repeats}{target}",
                )
            )
    finally:
        world.close()
    shares = [row.value for row in rows]
    rows.append(
        Row(
            "kinds delivered in at least half of their drops",
            float(sum(share >= 0.5 for share in shares)),
            "kinds",
            f"of {len(shares)}; {sum(share == 0 for share in shares)} never",
        )
    )
    return rows


def bench_asp(cfg: Any) -> list[Row]:
    """The ``asp`` suite (issue 5): action-selection env steps/s (random choices, heaps of 20, planning and
    execution included), DQN update ms at batch 128, and the learned ASP's decision ms."""
    import torch
    from tensordict import TensorDict
    from torchrl.data import LazyTensorStorage, OneHot, TensorDictReplayBuffer
    from torchrl.objectives import SoftUpdate

    from mssearch.rl.asp_env import SCALARS, ActionSelectionEnv
    from mssearch.rl.dqn import make_loss, make_modules

    rows: list[Row] = []
    env = ActionSelectionEnv(heap=20)
    rng = np.random.default_rng(0)
    steps, start = 0, time.perf_counter()
    try:
        for episode in range(max(1, cfg.bench.repeats // 2)):
            env.reset(seed=BENCH_SEED + episode)
            done = False
            while not done:
                *_, terminated, truncated, _ = env.step(int(rng.integers(0, 3)))
                steps += 1
                done = terminated or truncated
        seconds = time.perf_counter() - start
        rows.append(
            Row(
                "ASP env steps/s, 20 objects, 1 worker",
                steps / seconds,
                "steps/s",
                f"{steps} random choices, heap building included",
            )
        )
    finally:
        env.close()
    modules = make_modules(OneHot(3), cfg.train)
    loss = make_loss(modules, cfg.train)
    optimizer = torch.optim.Adam(loss.parameters(), lr=1e-4)
    updater = SoftUpdate(loss, tau=0.005)
    size = 1024
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(size), batch_size=128)
    actions = torch.nn.functional.one_hot(torch.randint(0, 3, (size,)), 3)
    buffer.extend(
        TensorDict(
            {
                "image": torch.rand(size, 2, 40, 40),
                "scalars": torch.rand(size, SCALARS),
                "action": actions,
                ("next", "image"): torch.rand(size, 2, 40, 40),
                ("next", "scalars"): torch.rand(size, SCALARS),
                ("next", "reward"): torch.randn(size, 1),
                ("next", "done"): torch.zeros(size, 1, dtype=torch.bool),
                ("next", "terminated"): torch.zeros(size, 1, dtype=torch.bool),
            },
            batch_size=[size],
        )
    )

    if cfg.train.symmetry:  # as train_asp does: the mirrors' cost is part of each update
        from mssearch.rl.symmetry import MirrorAugmentation

        buffer.append_transform(MirrorAugmentation())

    def dqn_update() -> None:
        value = loss(buffer.sample())["loss"]
        optimizer.zero_grad()
        value.backward()
        optimizer.step()
        updater.step()

    dqn_update()
    rows.append(
        Row(
            "DQN update, batch 128" + (", mirrored samples" if cfg.train.symmetry else ""),
            1000 * _median_seconds(dqn_update, 20),
            "ms",
            f"{torch.get_num_threads()} torch threads",
        )
    )
    from mssearch.perception.scene import observe
    from mssearch.policies.learned_asp import POLICY_KIND, LearnedAsp

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "asp_policy.pt"
        torch.save({"kind": POLICY_KIND, "network": modules["network"].state_dict()}, path)
        policy = LearnedAsp(path, cfg.push_env.height_scale)
    world = make_world(cfg)
    try:
        world.new_trial(BENCH_SEED, 20)
        scene = observe(world, world.render(), cfg.perception.min_target_pixels)
        torch.set_num_threads(1)
        objects = list(scene.masks)
        decision_ms = 1000 * _median_seconds(lambda: [policy.select(scene, ooi, 0.5, 0.6) for ooi in objects], 10)
    finally:
        world.close()
    rows.append(
        Row(
            "learned ASP decision per object, 1 thread",
            decision_ms / len(objects),
            "ms",
            "the plug-in: observation crops, float64 Q-network, values on their grid, argmax",
        )
    )
    return rows


def bench_sweep(cfg: Any) -> list[Row]:
    """The ``sweep`` suite (issue 6): the paper's benchmark sweep (setups 1-4 x heaps 10 and 20) run as a user
    runs it, ``mssearch eval -m ...`` with ``bench.sweep_launcher``, ``bench.sweep_episodes`` episodes per job
    (heaps of the validation split, the shipped policies); episodes per hour and the projected wall time of
    the full 8 x 100 sweep. The sweep's merged report is kept in the bench run dir (``sweep/report``)."""
    import subprocess
    import sys

    folder = output_dir() / "sweep"
    episodes = cfg.bench.sweep_episodes
    launcher = [] if cfg.bench.sweep_launcher == "basic" else [f"hydra/launcher={cfg.bench.sweep_launcher}"]
    command = [
        sys.executable,
        "-m",
        "mssearch.cli",
        "eval",
        "-m",
        "setup=1,2,3,4",
        "heap=10,20",
        f"eval.episodes={episodes}",
        "eval.split=validation",
        "eval.progress=false",
        *launcher,
        f"hydra.sweep.dir={folder}",
    ]
    start = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if result.returncode != 0:
        raise RuntimeError(f"the benchmark sweep failed:\n{result.stderr[-2000:]}")
    records = [r for path in folder.glob("*/episodes.jsonl") for r in map(json.loads, path.read_text().splitlines())]
    per_hour = 3600.0 * len(records) / seconds
    jobs = len(list(folder.glob("*/episodes.jsonl")))
    detail = f"{jobs} jobs x {episodes} episodes, launcher {cfg.bench.sweep_launcher}, start-up included"
    rows = [
        Row("sweep episodes per hour, setups 1-4 x heaps 10/20", per_hour, "episodes/h", detail),
        Row("sweep wall time, measured", seconds / 60.0, "min", f"{len(records)} episodes"),
        Row(
            "full 8 x 100 sweep, projected wall time",
            800.0 / per_hour * 60.0,
            "min",
            "target <= 45 min on the 2-core machine",
        ),
    ]
    for setup in (1, 2, 3, 4):
        for heap in (10, 20):
            mine = [r for r in records if r["setup"] == setup and r["heap"] == heap]
            if mine:
                rows.append(
                    Row(
                        f"setup {setup}, heap {heap}: wall s per episode",
                        float(np.mean([r["wall_s"] for r in mine])),
                        "s",
                        f"{sum(r['success'] for r in mine)}/{len(mine)} succeeded",
                    )
                )
    return rows


SUITES: dict[str, Callable[[Any], list[Row]]] = {
    "sim": bench_sim,
    "policies": bench_policies,
    "push": bench_push,
    "push_reward": bench_push_reward,
    "asp": bench_asp,
    "sweep": bench_sweep,
    "graspable": bench_graspable,
}


def bench(cfg: Any) -> Path:
    """Run the suite ``bench.suite``, print a table and write ``bench.output`` (JSON) into the run dir."""
    rows = SUITES[cfg.bench.suite](cfg)
    table = pd.DataFrame([row.__dict__ for row in rows])
    with pd.option_context("display.max_colwidth", 80, "display.width", 200):
        print(table.to_string(index=False, float_format=lambda value: f"{value:.4g}"))
    path = output_dir() / cfg.bench.output
    atomic_write_text(path, json.dumps([row.__dict__ for row in rows], indent=2))
    print(f"wrote {path}")
    return path

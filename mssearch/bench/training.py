"""Suites ``push``, ``asp``, ``grasp`` and ``selection``: the training envs' steps/s, grasp labels and selection
episodes per second, an update's ms, the learned plug-ins' planning ms, and the paper's push budget projected."""

from __future__ import annotations

import functools
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, OneHot
from torchrl.envs import ParallelEnv
from torchrl.objectives import SoftUpdate

from mssearch.bench.common import BENCH_SEED, Row, median_seconds
from mssearch.config import (
    AspEnvConfig,
    DqnConfig,
    GraspDataConfig,
    PushEnvConfig,
    SacConfig,
    SelectionDataConfig,
    SelectionTrainConfig,
)
from mssearch.eval.observations import load_episodes
from mssearch.perception.scene import observe
from mssearch.policies.learned.asp import LearnedAsp
from mssearch.policies.learned.checkpoints import ASP_KIND, SELECTION_KIND
from mssearch.policies.learned.observations import SCALARS
from mssearch.policies.learned.push import LearnedPushPolicy
from mssearch.policies.learned.selection import selection_network
from mssearch.policies.setups import heuristic_policy, make_policy
from mssearch.rl.asp import dqn
from mssearch.rl.asp.env import make_asp_env
from mssearch.rl.common.loop import make_replay_buffer
from mssearch.rl.common.symmetry import D4Augmentation, MirrorAugmentation
from mssearch.rl.grasp.labels import collect_shard, listed_parts
from mssearch.rl.push import sac
from mssearch.rl.selection.data import collect_shard as collect_selection
from mssearch.rl.selection.offline import Dataset, Learner
from mssearch.sim.factory import make_world
from mssearch.spec import Experiment


def bench_push(spec: Experiment) -> list[Row]:
    """The ``push`` suite: push-env steps/s with 1 and 2 workers (random actions, TorchRL ParallelEnv for 2), SAC
    update ms at batch 256, learned-push planning ms, and the paper's budget projected: the env at ``push_env``,
    SAC at ``train push``'s defaults."""
    rows: list[Row] = []
    settings, env_settings = SacConfig(), spec.push_env or PushEnvConfig()
    run = replace(spec, sac=settings, push_env=env_settings)
    steps = spec.bench.repeats * 3
    rates = {}
    for workers in (1, 2):
        fns = [functools.partial(sac.make_env, run, BENCH_SEED + index) for index in range(workers)]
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
                f"random actions{', wall-projected' if settings.wall_projection else ''}, heap {env_settings.heap}, "
                f"{env_settings.width}x{env_settings.height}",
            )
        )
    modules = sac.make_modules(Bounded(low=-1.0, high=1.0, shape=(6,)))
    loss = sac.make_loss(modules, settings)
    optimizer = torch.optim.Adam(list(modules["encoder"].parameters()) + list(loss.parameters()), lr=3e-4)
    updater = SoftUpdate(loss, tau=0.005)
    timings = {}
    for augmentation in (None, D4Augmentation()):
        buffer = make_replay_buffer(2048, 256, augmentation)
        buffer.extend(sac.random_transitions(2048))
        timings[augmentation is not None] = 1000 * median_seconds(
            lambda buffer=buffer: sac.update(buffer.sample(), modules, loss, optimizer, updater, 0.005), 20
        )
    update_ms, augmented_ms = timings[False], timings[True]
    rows.append(Row("SAC update, batch 256", update_ms, "ms", f"{torch.get_num_threads()} torch threads"))
    rows.append(
        Row("SAC update, batch 256, sac.symmetry", augmented_ms, "ms", "the D4 augmentation of each sample included")
    )
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "push_policy.pt"
        # Trained as train push is configured (by default with the wall projection, whose pushes into a wall the
        # plug-in projects): the planning measured is that of such a policy.
        sac.export_policy(modules, loss, path, {"config": {"sac": {"wall_projection": bool(settings.wall_projection)}}})
        policy = LearnedPushPolicy(path, spec.setup.section("fsp").distance, spec.world.cell.transit_height)
        world = make_world(spec.world)
        try:
            world.new_trial(BENCH_SEED, 20)
            scene = observe(world, world.render(), spec.world.min_target_pixels)
            torch.set_num_threads(1)
            for ooi in scene.masks:  # warm-up: the first calls of a fresh process are slower
                policy.plan(scene, ooi)
            times = []
            # Ten passes over every visible object: a median of fewer samples is noisy on a shared machine.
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
    budget = settings.episodes * env_settings.pushes
    # The first sac.init_random_steps steps collect without updates; each later one runs updates_per_step.
    updated = max(0, budget - settings.init_random_steps)
    step_ms = augmented_ms if settings.symmetry else update_ms
    seconds = budget / rates[2] + updated * settings.updates_per_step * step_ms / 1000.0
    rows.append(
        Row(
            "paper budget (12k episodes x 5 pushes, 5 updates/step), 2 workers",
            seconds / 3600.0,
            "hours",
            f"{budget} steps at 1/{rates[2]:.2f} s + {updated} x {settings.updates_per_step} x {step_ms:.0f} ms",
        )
    )
    return rows


def bench_asp(spec: Experiment) -> list[Row]:
    """The ``asp`` suite: action-selection env steps/s (random choices, heaps of 20, planning and execution
    included), DQN update ms at batch 128, and the learned ASP's decision ms: the env at ``asp_env`` on heaps of
    20, DQN at ``train asp``'s defaults."""
    rows: list[Row] = []
    settings = DqnConfig()
    env = make_asp_env(replace(spec, asp_env=replace(spec.asp_env or AspEnvConfig(), heap=20)))
    rng = np.random.default_rng(0)
    steps, start = 0, time.perf_counter()
    try:
        for episode in range(max(1, spec.bench.repeats // 2)):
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
    modules = dqn.make_modules(OneHot(3), settings)
    loss = dqn.make_loss(modules, settings)
    optimizer = torch.optim.Adam(loss.parameters(), lr=1e-4)
    updater = SoftUpdate(loss, tau=0.005)
    size = 1024
    # As train asp samples: the mirrors' cost is part of each update.
    buffer = make_replay_buffer(size, 128, MirrorAugmentation() if settings.symmetry else None)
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

    def dqn_update() -> None:
        value = loss(buffer.sample())["loss"]
        optimizer.zero_grad()
        value.backward()
        optimizer.step()
        updater.step()

    dqn_update()
    rows.append(
        Row(
            "DQN update, batch 128" + (", mirrored samples" if settings.symmetry else ""),
            1000 * median_seconds(dqn_update, 20),
            "ms",
            f"{torch.get_num_threads()} torch threads",
        )
    )
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "asp_policy.pt"
        torch.save({"kind": ASP_KIND, "network": modules["network"].state_dict()}, path)
        policy = LearnedAsp(path)
    world = make_world(spec.world)
    try:
        world.new_trial(BENCH_SEED, 20)
        scene = observe(world, world.render(), spec.world.min_target_pixels)
        torch.set_num_threads(1)
        objects = list(scene.masks)
        decision_ms = 1000 * median_seconds(lambda: [policy.select(scene, ooi, 0.5, 0.6) for ooi in objects], 10)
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


def bench_grasp(spec: Experiment) -> list[Row]:
    """The ``grasp`` suite: grasp candidates labelled in physics per second by one worker (heaps built, played,
    saved; every candidate restored and executed; ``mssearch/rl/grasp/labels.py``), with what the labels hold."""
    states = max(1, spec.bench.repeats // 2)
    data = GraspDataConfig(states=states, seed=BENCH_SEED)
    run = replace(spec, grasp_data=data)
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        collect_shard(run, Path(folder))
        seconds = time.perf_counter() - start
        parts = [np.load(Path(folder) / entry["part"]) for entry in listed_parts(Path(folder))]
    lifted = np.concatenate([part["lifted"] for part in parts])
    executed = np.concatenate([part["executed"] for part in parts])
    accepted = np.concatenate([part["analytic"] >= 0 for part in parts])
    detail = f"{states} states of heaps {list(data.heaps)}, {len(lifted)} candidates, state building included"
    return [
        Row("labelled grasps per second, 1 worker", len(lifted) / seconds, "grasps/s", detail),
        Row("labelled grasps: executed", float(executed.mean()), "share", "the rest refused by reach or bin walls"),
        Row("labelled grasps: lifted the object", float(lifted.mean()), "share", f"{int(lifted.sum())} positives"),
        Row("labelled grasps: accepted by the analytic planner", float(accepted.mean()), "share", "quality >= 0"),
    ]


def bench_selection(spec: Experiment) -> list[Row]:
    """The ``selection`` suite (setup 5): a decision's ms on heaps of ``heap`` (every visible object's grasp and push
    planned, all pairs scored in one batch) beside the heuristic's on the same scenes; episodes stored per second by
    one worker (``mssearch/rl/selection/data.py``); pair-DQN updates per second at ``selection_train.batch_size``
    (``train selection``'s settings at their defaults)."""
    setup = spec.setups[5]
    train = SelectionTrainConfig()
    with tempfile.TemporaryDirectory() as folder:
        if setup.asp.checkpoint is None:  # none ships: an untrained network costs the same
            torch.save({"kind": SELECTION_KIND, "network": selection_network().state_dict()}, f"{folder}/net.pt")
            setup = replace(setup, asp=replace(setup.asp, checkpoint=f"{folder}/net.pt"))
        world = make_world(spec.world)
        try:
            learned, heuristic = make_policy(setup), heuristic_policy(setup)
            times: dict[str, list[float]] = {"pairs": [], "scoring": [], "heuristic": []}
            objects = []
            for index in range(max(1, spec.bench.repeats // 2)):
                world.new_trial(BENCH_SEED + index, spec.heap)
                scene = observe(world, world.render(), spec.world.min_target_pixels)
                objects.append(len(scene.masks))
                for name, policy in (("pairs", learned), ("heuristic", heuristic)):
                    policy.begin_episode(BENCH_SEED + index)
                    start = time.perf_counter()
                    first = next(iter(policy.decisions(scene)), None)
                    times[name].append(1000 * (time.perf_counter() - start))
                    if name == "pairs" and first is not None:
                        times["scoring"].append(first.asp_ms)
        finally:
            world.close()
        data_settings = SelectionDataConfig(
            episodes=max(1, spec.bench.repeats // 5), seed=BENCH_SEED, heaps=[spec.heap]
        )
        start = time.perf_counter()
        collect_selection(replace(spec, setup=setup, selection_data=data_settings), Path(folder) / "data")
        seconds = time.perf_counter() - start
        episodes = load_episodes([Path(folder) / "data"])
    rows = int(sum(np.count_nonzero(e["chosen"] >= 0) for e in episodes))
    data = Dataset(episodes, train, data_settings.max_actions)
    learner = Learner(train)
    batch = train.batch_size
    picks = torch.randint(len(data.train), (batch,))
    update_seconds = median_seconds(lambda: learner.update(data.states(data.train[picks].clone())), spec.bench.repeats)
    scene_detail = f"heap {spec.heap}, {np.mean(objects):.1f} visible objects, learned grasp and push"
    return [
        Row(
            "setup 5 decision ms per step",
            float(np.median(times["pairs"])),
            "ms",
            f"every object planned; {scene_detail}",
        ),
        Row("setup 5 pair scoring ms per step", float(np.median(times["scoring"])), "ms", "all objects in one batch"),
        Row(
            "heuristic decision ms per step", float(np.median(times["heuristic"])), "ms", f"same scenes; {scene_detail}"
        ),
        Row(
            "selection data: executed actions stored per second, 1 worker",
            rows / seconds,
            "steps/s",
            f"{len(episodes)} episodes of heap {spec.heap}, heuristic with epsilon {data_settings.epsilon}",
        ),
        Row("selection data: episodes per hour, 1 worker", 3600 * len(episodes) / seconds, "episodes/h"),
        Row(
            "selection pair-DQN updates per second",
            1.0 / update_seconds,
            "updates/s",
            f"batch {batch} states of up to {data.image.shape[1]} objects, {torch.get_num_threads()} torch threads",
        ),
    ]

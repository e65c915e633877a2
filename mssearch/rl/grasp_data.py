"""Grasp candidates labelled by physics in our own heaps: the data a grasp-quality network learns from (Dex-Net
2.0 learned its GQ-CNN from analytic labels; here the label is what the benchmark's own grasp does).

A *state* is a heap of one of ``grasp_data.heaps`` objects on a ``train`` seed, fresh or after up to
``grasp_data.max_actions`` actions of setup 1's hierarchy (so that partly cleared heaps and half-covered targets
are in the data), saved in memory (``World.save_state``). Its *candidates* are planar parallel-jaw grasps on every
visible object (:func:`sample_candidates`): a centre on the object's mask, an axis angle, the opening to its width
there and a pad depth below its top, sampled whether or not the analytic planner accepts them, plus the planner's
own grasp and two perturbations of it (:func:`planned_candidates`); beside each, the
planner's robust quality at that centre and axis (-1 where it rejects it) is the baseline. Each candidate is
*labelled* by restoring the state and running the benchmark's own approach, squeeze and lift
(``primitives.lift``): lifted or not, and which object came up. Only the primitive's own safety checks (reach,
the hand against the bin walls) skip execution.

Data go into a shard folder, one ``part_<n>.npz`` per state (crops, grasp parameters, labels) written atomically,
then one line in ``manifest.jsonl``; a shard resumes after its last listed part (a part written but not listed,
after a kill, is written again, the same), and readers take only listed parts: no loss, no double counting.
States are seeded by (``grasp_data.seed``, shard, part), so shards are independent jobs (a Hydra multirun over
``grasp_data.shard``) and the same shard gives the same data anywhere.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mssearch.config import Config, GraspConfig
from mssearch.eval.records import drop_partial_line
from mssearch.eval.rollout import play
from mssearch.perception.scene import SceneObservation, observe
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.policies.learned.observations import GRASP_CROP, grasp_crop
from mssearch.policies.setups import make_policy
from mssearch.seeds import draw_train_seed
from mssearch.sim import primitives
from mssearch.sim.factory import make_world
from mssearch.sim.panda import PAD_GAP_OPEN
from mssearch.sim.world import World

MANIFEST = "manifest.jsonl"
MIN_PIXELS = 50  # objects with fewer visible pixels get no candidates
FLOOR_CLEARANCE = 0.012  # m: the pads' centre stays this far above the bin floor (the planner's bound)


@dataclass
class Candidate:
    """A planar grasp in the image: centre (u, v), closing-axis image angle (rad), opening (m, pad gap), the
    pads' centre height (m, world z) and the object's top along the axis (m)."""

    centre_uv: tuple[float, float]
    angle: float
    opening: float
    pad_height: float
    top: float


def sample_candidates(
    scene: SceneObservation, ooi: int, rng: np.random.Generator, count: int, grasp: GraspConfig
) -> list[Candidate]:
    """``count`` candidates on object ``ooi``: centres on its mask (half near its edges, half anywhere on it),
    uniform axis angles; the opening spans the mask along the axis plus ``grasp.width_margin`` a side (the open
    pads' full 77.8 mm where it is wider); the pads ``grasp.min_depth`` to ``grasp.max_depth`` below the top."""
    mask = scene.masks.get(ooi)
    if mask is None or np.count_nonzero(mask) < MIN_PIXELS:
        return []
    rows, cols = np.nonzero(mask)
    padded = np.pad(mask, 1)
    interior = padded[:-2, 1:-1] & padded[2:, 1:-1] & padded[1:-1, :-2] & padded[1:-1, 2:]
    edge = mask & ~interior
    edge_rows, edge_cols = np.nonzero(edge)
    candidates = []
    for index in range(count):
        if index % 2 == 0 and len(edge_rows):
            pick = rng.integers(len(edge_rows))
            centre = np.array([edge_cols[pick], edge_rows[pick]], dtype=float)
        else:
            pick = rng.integers(len(rows))
            centre = np.array([cols[pick], rows[pick]], dtype=float)
        centre += rng.uniform(-0.5, 0.5, 2)
        angle = float(rng.uniform(0.0, math.pi))
        width, top = _extent(scene, mask, centre, angle)
        opening = min(PAD_GAP_OPEN, width + 2 * grasp.width_margin)
        depth = float(rng.uniform(grasp.min_depth, grasp.max_depth))
        pad_height = max(top - depth, scene.floor_height + FLOOR_CLEARANCE)
        candidates.append(Candidate((float(centre[0]), float(centre[1])), angle, opening, pad_height, top))
    return candidates


def _extent(scene: SceneObservation, mask: np.ndarray, centre: np.ndarray, angle: float) -> tuple[float, float]:
    """The mask's width (m) along the axis through ``centre`` (the run of mask pixels that holds it, at most the
    open pads' reach) and the highest point of the heights on that run."""
    pixel = scene.metres_per_pixel(scene.camera_height - scene.floor_height)
    reach = int(math.ceil(PAD_GAP_OPEN / pixel)) + 2
    steps = np.arange(-reach, reach + 1)
    points = centre[None, :] + steps[:, None] * np.array([math.cos(angle), math.sin(angle)])
    u = np.clip(np.round(points[:, 0]).astype(int), 0, mask.shape[1] - 1)
    v = np.clip(np.round(points[:, 1]).astype(int), 0, mask.shape[0] - 1)
    inside = mask[v, u]
    low = reach
    while low > 0 and inside[low - 1]:
        low -= 1
    high = reach
    while high < len(steps) - 1 and inside[high + 1]:
        high += 1
    run = slice(low, high + 1)
    return (high - low + 1) * pixel, float(scene.heights[v[run], u[run]].max())


def planned_candidates(
    scene: SceneObservation, ooi: int, planner: AntipodalGraspPlanner, rng: np.random.Generator, count: int
) -> list[Candidate]:
    """The analytic planner's grasp of ``ooi`` (if it finds one) and ``count`` perturbations of it (centre by
    ``grasp.centre_noise``, angle by ``grasp.angle_noise_deg``, as its robustness draws them): the region where
    the baseline is confident, so that both qualities are compared where either says yes."""
    plan = planner.plan(scene, ooi)
    if plan is None:
        return []
    (u1, v1), (u2, v2) = plan.contacts
    centre, angle = np.array([(u1 + u2) / 2.0, (v1 + v2) / 2.0]), math.atan2(v2 - v1, u2 - u1) % math.pi
    pad_height, top = plan.centre[2] - plan.depth, plan.centre[2]
    pixel = scene.metres_per_pixel(scene.camera_height - top)
    config = planner.config
    found = [Candidate((float(centre[0]), float(centre[1])), angle, plan.width, pad_height, top)]
    for _ in range(count):
        moved = centre + rng.normal(0.0, config.centre_noise / pixel, 2)
        turned = angle + rng.normal(0.0, math.radians(config.angle_noise_deg))
        found.append(Candidate((float(moved[0]), float(moved[1])), float(turned), plan.width, pad_height, top))
    return found


def world_grasp(scene: SceneObservation, candidate: Candidate) -> tuple[tuple[float, float, float], float]:
    """The candidate as :func:`primitives.grasp` takes it: the world point above its centre on the object's top
    (m) and the closing axis's world angle (rad)."""
    u, v = candidate.centre_uv
    depth = scene.camera_height - candidate.top
    here = scene.world_point(u, v, depth)
    there = scene.world_point(u + 10.0 * math.cos(candidate.angle), v + 10.0 * math.sin(candidate.angle), depth)
    return (float(here[0]), float(here[1]), candidate.top), math.atan2(there[1] - here[1], there[0] - here[0])


def label(world: World, state: int, scene: SceneObservation, candidate: Candidate) -> dict:
    """Restore ``state`` and execute ``candidate`` with the benchmark's approach, squeeze and lift."""
    world.restore_state(state)
    centre, axis = world_grasp(scene, candidate)
    outcome = primitives.lift(world, centre, axis, candidate.opening, candidate.top - candidate.pad_height)
    grasped = world.objects.get(outcome.grasped) if outcome.grasped is not None else None
    return {"executed": outcome.executed, "lifted": outcome.lifted, "grasped": grasped, "reason": outcome.reason}


def build_state(world: World, cfg: Config, rng: np.random.Generator) -> tuple[int, SceneObservation, dict]:
    """A heap on a train seed, played for up to ``grasp_data.max_actions`` actions of setup 1's hierarchy, saved;
    its scene and what made it."""
    heap = int(rng.choice(list(cfg.grasp_data.heaps)))
    seed = draw_train_seed(rng)
    actions = int(rng.integers(0, cfg.grasp_data.max_actions + 1))
    world.new_trial(seed, heap)
    if actions:
        played = play(world, make_policy(cfg), actions, cfg.perception.min_target_pixels).record
        actions = played["n_actions"]
    state = world.save_state()
    scene = observe(world, world.render(), cfg.perception.min_target_pixels)
    return state, scene, {"seed": seed, "heap": heap, "actions": actions}


def collect_part(world: World, cfg: Config, planner: AntipodalGraspPlanner, rng: np.random.Generator) -> dict:
    """One state's labelled candidates as arrays (see the module docstring)."""
    state, scene, origin = build_state(world, cfg, rng)
    rows: dict[str, list] = {key: [] for key in ("crop", "opening", "depth", "analytic", "executed", "lifted")}
    rows.update({"object": [], "grasped": [], "is_target": []})
    for ooi in sorted(scene.masks):
        sampled = sample_candidates(scene, ooi, rng, cfg.grasp_data.candidates, cfg.grasp)
        if not sampled:
            continue
        for candidate in planned_candidates(scene, ooi, planner, rng, 2) + sampled:
            outcome = label(world, state, scene, candidate)
            mask = scene.masks[ooi]
            rows["crop"].append(grasp_crop(scene, mask, candidate.centre_uv, candidate.angle, candidate.pad_height))
            rows["opening"].append(candidate.opening)
            rows["depth"].append(candidate.top - candidate.pad_height)
            rows["analytic"].append(planner.quality_at(scene, ooi, candidate.centre_uv, candidate.angle))
            rows["executed"].append(outcome["executed"])
            rows["lifted"].append(outcome["lifted"] and outcome["grasped"] == world.objects[ooi])
            rows["object"].append(world.objects[ooi])
            rows["grasped"].append(outcome["grasped"] or "")
            rows["is_target"].append(ooi == world.target)
    arrays = {
        "crop": np.asarray(rows["crop"], np.float16).reshape(-1, 2, GRASP_CROP, GRASP_CROP),
        "opening": np.asarray(rows["opening"], np.float32),
        "depth": np.asarray(rows["depth"], np.float32),
        "analytic": np.asarray(rows["analytic"], np.float32),
        "executed": np.asarray(rows["executed"], bool),
        "lifted": np.asarray(rows["lifted"], bool),
        "is_target": np.asarray(rows["is_target"], bool),
        "object": np.asarray(rows["object"], str),
        "grasped": np.asarray(rows["grasped"], str),
    }
    return {"arrays": arrays, "origin": origin}


def listed_parts(folder: Path) -> list[dict]:
    """The manifest's entries, one per finished part (a last line cut by a kill is ignored)."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return []
    entries = []
    for line in path.read_text().splitlines():
        try:
            entries.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return entries


def collect_shard(cfg: Config, folder: Path) -> Path:
    """Fill ``folder`` with the ``grasp_data.states`` parts of shard ``grasp_data.shard``, resuming after the parts
    its manifest lists."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    drop_partial_line(folder / MANIFEST)  # a line cut by a kill: its part is collected again
    done = len(listed_parts(folder))
    world = make_world(cfg)
    planner = AntipodalGraspPlanner(cfg.grasp)
    try:
        with open(folder / MANIFEST, "a", encoding="utf-8") as manifest:
            for index in range(done, cfg.grasp_data.states):
                rng = np.random.default_rng([cfg.grasp_data.seed, cfg.grasp_data.shard, index])
                part = collect_part(world, cfg, planner, rng)
                name = f"part_{index:06d}.npz"
                temporary = folder / f".{name}.tmp.npz"
                np.savez_compressed(temporary, **part["arrays"])
                os.replace(temporary, folder / name)
                entry = {"part": name, "candidates": len(part["arrays"]["lifted"]), **part["origin"]}
                manifest.write(json.dumps(entry) + "\n")
                manifest.flush()
                os.fsync(manifest.fileno())
    finally:
        world.close()
    return folder

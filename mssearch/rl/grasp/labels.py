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
A finished shard is also *packed* into ``labels.npz`` (:func:`pack_shard`): the labels without their crops, with
every state's object poses: about 70 bytes a candidate where a part takes 1.3 kB (a heap of 20: 293 candidates,
372 kB of parts, 20 kB packed). :func:`unpack_shard` renders the crops again (1.7 s for that state, whose labels
took 100 s), so that the physics labels, the costly part, can live in git and pool across sessions and machines.
A share ``grasp_data.urdf_share`` of the heaps comes from a URDF folder (by default PyBullet's ``random_urdfs``), so
that the network is not tuned to the built-in set's primitive shapes. States are seeded by (``grasp_data.seed``,
shard, part), so shards are independent jobs (a Hydra multirun over
``grasp_data.shard``) and the same shard gives the same data anywhere.
"""

from __future__ import annotations

import json
import logging
import math
import os
from dataclasses import replace
from pathlib import Path
from typing import TextIO

import numpy as np

from mssearch.config import ConfigError, GraspConfig, LearnedGraspConfig, ObjectSource
from mssearch.eval.records import drop_partial_line
from mssearch.eval.rollout import play
from mssearch.io import atomic_savez
from mssearch.perception.scene import SceneObservation, observe
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.policies.learned.grasp import LearnedGraspPolicy
from mssearch.policies.learned.grasp_candidates import (
    Candidate,
    planned_candidates,
    sample_candidates,
    sample_tilted,
    world_grasp,
)
from mssearch.policies.learned.observations import GRASP_CROP, grasp_crops
from mssearch.policies.setups import make_policy
from mssearch.seeds import draw_train_seed
from mssearch.sim import primitives
from mssearch.sim.client import DATA_PATH
from mssearch.sim.factory import make_world
from mssearch.sim.world import World
from mssearch.spec import Experiment

log = logging.getLogger(__name__)
MANIFEST = "manifest.jsonl"
PACKED = "labels.npz"  # a shard's labels without their crops (:func:`pack_shard`); copies end in ``.labels.npz``
# Each candidate's columns in a part (beside ``crop``, which a packed shard leaves out, and the state's ``poses``).
COLUMNS = (
    "opening", "depth", "tilt", "analytic", "executed", "lifted", "is_target", "object", "grasped", "source",
    "centre_uv", "angle", "pad_height", "body",
)  # fmt: skip


def label(world: World, state: int, scene: SceneObservation, candidate: Candidate) -> dict:
    """Restore ``state`` and execute ``candidate`` with the benchmark's approach, squeeze and lift."""
    world.restore_state(state)
    centre, axis = world_grasp(scene, candidate)
    depth = candidate.top - candidate.pad_height
    outcome = primitives.lift(world, centre, axis, candidate.opening, depth, until_decided=True, tilt=candidate.tilt)
    grasped = world.objects.get(outcome.grasped) if outcome.grasped is not None else None
    return {"executed": outcome.executed, "lifted": outcome.lifted, "grasped": grasped, "reason": outcome.reason}


def build_state(world: World, spec: Experiment, rng: np.random.Generator) -> tuple[int, SceneObservation, dict]:
    """A heap on a train seed, played for up to ``grasp_data.max_actions`` actions of setup 1's hierarchy, saved;
    its scene and what made it."""
    heap = int(rng.choice(list(spec.grasp_data.heaps)))
    seed = draw_train_seed(rng)
    actions = int(rng.integers(0, spec.grasp_data.max_actions + 1))
    world.new_trial(seed, heap)
    if actions:
        actions = play(world, make_policy(spec.setup), seed, actions, spec.world.min_target_pixels).n_actions
    state = world.save_state()
    scene = observe(world, world.render(), spec.world.min_target_pixels)
    return state, scene, {"seed": seed, "heap": heap, "actions": actions}


def propose(
    scene: SceneObservation,
    ooi: int,
    proposer: LearnedGraspPolicy,
    rng: np.random.Generator,
    pool: int,
    best: int,
    grasp: GraspConfig,
) -> list[Candidate]:
    """The ``best`` of ``pool`` candidates sampled on ``ooi`` as ``proposer`` ranks them (highest first, ties in
    draw order): the grasps that network would choose. A proposer that scores tilted candidates (it takes the
    approach) draws them too, as many per top-down one as its plug-in does."""
    drawn = sample_candidates(scene, ooi, rng, pool, grasp)
    if not drawn:
        return []
    if proposer.tilted:
        count = max(1, round(pool * proposer.tilted / proposer.samples))
        drawn += sample_tilted(scene, ooi, rng, count, grasp, proposer.max_tilt)
    ranked = np.argsort(-proposer.score(scene, ooi, drawn), kind="stable")
    return [drawn[index] for index in ranked[:best]]


def collect_part(
    worlds: dict[str, World],
    spec: Experiment,
    planner: AntipodalGraspPlanner,
    rng: np.random.Generator,
    proposer: LearnedGraspPolicy | None = None,
) -> dict:
    """One state's labelled candidates as arrays (see the module docstring), in the world of the built-in set or,
    for a share ``grasp_data.urdf_share`` of the states, in the world of the URDF folder. ``source`` says where each
    candidate came from: ``planned`` (the analytic planner's grasp and its perturbations), ``sampled``,
    ``proposed`` (the ``proposer`` network's best ``grasp_data.best`` of ``grasp_data.proposals``) or ``tilted``
    (``grasp_data.tilted`` sampled candidates leaning up to ``grasp_data.max_tilt_deg``; ``tilt`` holds each
    candidate's (about, across) lean in rad, zero for the top-down ones)."""
    source = "urdf" if spec.grasp_data.urdf_share > 0 and rng.random() < spec.grasp_data.urdf_share else "builtin"
    world = worlds[source]
    state, scene, origin = build_state(world, spec, rng)
    origin["objects"] = source
    poses = world.poses()  # the saved state's, before any label moves the heap: what rebuilds the crops
    rows: dict[str, list] = {key: [] for key in ("crop", "opening", "depth", "tilt", "analytic", "executed", "lifted")}
    rows.update({key: [] for key in ("centre_uv", "angle", "pad_height", "body")})
    rows.update({"object": [], "grasped": [], "is_target": [], "source": []})
    grasp = spec.setup.section("grasp")
    for ooi in sorted(scene.masks):
        # The target's grasps are the ones an episode turns on, and it is seldom visible in a heap of 20: it gets
        # ``target_candidates`` more sampled ones (and as many more tilted ones where tilted ones are drawn).
        extra = spec.grasp_data.target_candidates if ooi == world.target else 0
        sampled = sample_candidates(scene, ooi, rng, spec.grasp_data.candidates + extra, grasp)
        if not sampled:
            continue
        planned = planned_candidates(scene, ooi, planner, rng, 2)
        proposed = []
        if proposer is not None:
            settings = spec.grasp_data
            pool, best = settings.proposals, settings.best
            if ooi == world.target and settings.target_best:
                pool, best = max(1, round(pool * settings.target_best / max(best, 1))), settings.target_best
            proposed = propose(scene, ooi, proposer, rng, pool, best, grasp)
        tilted = []
        if spec.grasp_data.tilted:
            lean = math.radians(spec.grasp_data.max_tilt_deg)
            tilted = sample_tilted(scene, ooi, rng, spec.grasp_data.tilted + extra, grasp, lean)
        candidates = planned + sampled + proposed + tilted
        sources = [("planned", planned), ("sampled", sampled), ("proposed", proposed), ("tilted", tilted)]
        rows["source"] += [name for name, group in sources for _ in group]
        # One object's crops and analytic qualities at once: the height map and the mask's context built once.
        rows["crop"] += list(
            grasp_crops(scene, scene.masks[ooi], [(c.centre_uv, c.angle, c.pad_height) for c in candidates])
        )
        rows["analytic"] += planner.qualities_at(scene, ooi, [(c.centre_uv, c.angle) for c in candidates])
        for candidate in candidates:
            outcome = label(world, state, scene, candidate)
            rows["opening"].append(candidate.opening)
            rows["centre_uv"].append(candidate.centre_uv)
            rows["angle"].append(candidate.angle)
            rows["pad_height"].append(candidate.pad_height)
            rows["body"].append(ooi)
            rows["depth"].append(candidate.top - candidate.pad_height)
            rows["tilt"].append(candidate.tilt)
            rows["executed"].append(outcome["executed"])
            rows["lifted"].append(outcome["lifted"] and outcome["grasped"] == world.objects[ooi])
            rows["object"].append(world.objects[ooi])
            rows["grasped"].append(outcome["grasped"] or "")
            rows["is_target"].append(ooi == world.target)
    arrays = {
        "crop": np.asarray(rows["crop"], np.float16).reshape(-1, 2, GRASP_CROP, GRASP_CROP),
        "opening": np.asarray(rows["opening"], np.float32),
        "depth": np.asarray(rows["depth"], np.float32),
        "tilt": np.asarray(rows["tilt"], np.float32).reshape(-1, 2),
        "analytic": np.asarray(rows["analytic"], np.float32),
        "executed": np.asarray(rows["executed"], bool),
        "lifted": np.asarray(rows["lifted"], bool),
        "is_target": np.asarray(rows["is_target"], bool),
        "object": np.asarray(rows["object"], str),
        "grasped": np.asarray(rows["grasped"], str),
        "source": np.asarray(rows["source"], str),
        # What rebuilds the crops from a packed shard (:func:`unpack_shard`): each candidate's centre, axis angle
        # and pad height as sampled, the object it grasps, and every object's pose in the saved state.
        "centre_uv": np.asarray(rows["centre_uv"], np.float64).reshape(-1, 2),
        "angle": np.asarray(rows["angle"], np.float64),
        "pad_height": np.asarray(rows["pad_height"], np.float64),
        "body": np.asarray(rows["body"], np.int64),
        "poses": poses,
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


def _labelling_world(spec: Experiment, source: str) -> World:
    """The world of a part's ``objects``: ``builtin`` (the world's object set) or ``urdf`` (``grasp_data.urdf_root``,
    by default PyBullet's ``random_urdfs``)."""
    if source == "builtin":
        return make_world(spec.world)
    root = spec.grasp_data.urdf_root or str(DATA_PATH / "random_urdfs")
    objects = replace(spec.world.objects, source=ObjectSource.urdf_dir, root=root)
    return make_world(replace(spec.world, objects=objects))


def _append(manifest: TextIO, entry: dict) -> None:
    """One manifest line, on disk before the next part is started (its part file is written first): a killed
    shard resumes after the last line."""
    manifest.write(json.dumps(entry) + "\n")
    manifest.flush()
    os.fsync(manifest.fileno())


def collect_shard(spec: Experiment, folder: Path) -> Path:
    """Fill ``folder`` with the ``grasp_data.states`` parts of shard ``grasp_data.shard``, resuming after the parts
    its manifest lists."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    drop_partial_line(folder / MANIFEST)  # a line cut by a kill: its part is collected again
    done = len(listed_parts(folder))
    worlds = {"builtin": _labelling_world(spec, "builtin")}
    if spec.grasp_data.urdf_share > 0:
        worlds["urdf"] = _labelling_world(spec, "urdf")
    grasp = spec.setup.section("grasp")
    planner = AntipodalGraspPlanner(grasp)
    proposer = None
    if spec.grasp_data.policy is not None:
        samples = spec.setup.grasp.sections.get("learned_grasp", LearnedGraspConfig()).samples
        proposer = LearnedGraspPolicy(spec.grasp_data.policy, grasp, samples)
    try:
        with open(folder / MANIFEST, "a", encoding="utf-8") as manifest:
            for index in range(done, spec.grasp_data.states):
                rng = np.random.default_rng([spec.grasp_data.seed, spec.grasp_data.shard, index])
                part = collect_part(worlds, spec, planner, rng, proposer)
                name = f"part_{index:06d}.npz"
                atomic_savez(folder / name, **part["arrays"])
                _append(manifest, {"part": name, "candidates": len(part["arrays"]["lifted"]), **part["origin"]})
    finally:
        for world in worlds.values():
            world.close()
    pack_shard(folder)
    return folder


FINGERPRINT_TOLERANCE = 0.05  # per crop and channel, on sums over 1,024 pixels of values in [-1, 1]


def fingerprint(crops: np.ndarray) -> np.ndarray:
    """Each crop's sum per channel (N, 2): what an unpacked crop must reproduce within
    ``FINGERPRINT_TOLERANCE``. Not a digest: a pose set again (``World.show_poses``) differs from the settled one
    by about 1e-16 m, and the render by as much, which moves a few float16 values by one step (about 3e-5); an
    object moved by 3 mm (a test) moves the sums of the crops that see it by far more than the tolerance."""
    return np.asarray(crops, np.float32).sum(axis=(2, 3))


def pack_shard(folder: Path) -> Path:
    """Write ``folder/labels.npz``: every listed part's labels and candidates without their crops, the states'
    poses, the manifest and each crop's :func:`fingerprint`, in about 1/20 of the parts' size (a shard's physics
    labels are what costs; its crops are a render of the saved state, rebuilt by :func:`unpack_shard` in seconds a
    state). Parts written before they held
    their state's poses cannot be packed: a one-line error names the first."""
    folder = Path(folder)
    entries = listed_parts(folder)
    columns: dict[str, list[np.ndarray]] = {key: [] for key in (*COLUMNS, "part", "poses", "pose_part")}
    sums = []
    for index, entry in enumerate(entries):
        with np.load(folder / entry["part"]) as part:
            if "poses" not in part.files:
                raise ConfigError(f"{folder / entry['part']}: a part without its state's poses cannot be packed")
            for key in COLUMNS:
                columns[key].append(part[key])
            columns["part"].append(np.full(len(part["lifted"]), index, np.int64))
            columns["poses"].append(part["poses"])
            columns["pose_part"].append(np.full(len(part["poses"]), index, np.int64))
            sums.append(fingerprint(part["crop"]))
    arrays = {key: np.concatenate(values) for key, values in columns.items() if values}
    arrays["manifest"] = np.asarray([json.dumps(entry) for entry in entries], str)
    if sums:
        arrays["fingerprint"] = np.concatenate(sums)
    atomic_savez(folder / PACKED, **arrays)
    return folder / PACKED


def packed_files(folders: list[str] | list[Path]) -> list[Path]:
    """The packed shards (``*labels.npz``) below ``folders``, but for those beside a manifest (a shard folder's
    own pack: its parts are there)."""
    found = {path.resolve() for folder in map(Path, folders) for path in folder.rglob(f"*{PACKED}")}
    return sorted(path for path in found if not (path.parent / MANIFEST).is_file())


def unpack_shard(spec: Experiment, packed: Path, folder: Path) -> Path:
    """Rebuild the shard folder of a :func:`pack_shard` file: per state, its heap built again (``World.new_trial``,
    the same bodies), each object put at its stored pose and the scene rendered, then each candidate's crop from its
    stored centre, angle and pad height (the same crops to float16 rounding); a part is written only where every
    crop's :func:`fingerprint` matches the stored one (another renderer, camera or object set would not: those
    parts are left out and logged). Resumable like a collection: parts already listed in ``folder`` are kept."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    drop_partial_line(folder / MANIFEST)
    done = {entry["part"] for entry in listed_parts(folder)}
    with np.load(packed) as pack:
        data = {key: pack[key] for key in pack.files}
    worlds: dict[str, World] = {}
    mismatched = []
    try:
        with open(folder / MANIFEST, "a", encoding="utf-8") as manifest:
            for index, line in enumerate(data["manifest"]):
                entry = json.loads(str(line))
                if entry["part"] in done:
                    continue
                if entry["objects"] not in worlds:
                    worlds[entry["objects"]] = _labelling_world(spec, entry["objects"])
                world = worlds[entry["objects"]]
                world.new_trial(int(entry["seed"]), int(entry["heap"]))
                poses = data["poses"][data["pose_part"] == index]
                world.show_poses(poses)
                scene = observe(world, world.render(), spec.world.min_target_pixels)
                rows = data["part"] == index
                part = {key: data[key][rows] for key in COLUMNS}
                crops = np.zeros((int(rows.sum()), 2, GRASP_CROP, GRASP_CROP), np.float16)
                for body in np.unique(part["body"]):
                    select = np.flatnonzero(part["body"] == body)
                    if int(body) not in scene.masks:
                        break
                    grasps = [(tuple(part["centre_uv"][i]), part["angle"][i], part["pad_height"][i]) for i in select]
                    crops[select] = grasp_crops(scene, scene.masks[int(body)], grasps).astype(np.float16)
                if np.abs(fingerprint(crops) - data["fingerprint"][rows]).max(initial=0.0) > FINGERPRINT_TOLERANCE:
                    mismatched.append(entry["part"])
                    continue
                atomic_savez(folder / entry["part"], crop=crops, poses=poses, **part)
                _append(manifest, entry)
    finally:
        for world in worlds.values():
            world.close()
    if mismatched:
        log.warning("%s: %d of %d states rendered other crops and were left out (%s, ...)",
                    packed, len(mismatched), len(data["manifest"]), mismatched[0])  # fmt: skip
    return folder

"""Grasp candidates labelled in physics: the same candidate from the same saved state gets the same label, the
analytic baseline and the planner's own grasp are in the data, and a shard resumes without loss or duplicates."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mssearch.cli import experiment_for
from mssearch.perception.scene import observe
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.policies.learned.grasp_candidates import planned_candidates, sample_candidates
from mssearch.rl.grasp.labels import (
    MANIFEST,
    PACKED,
    collect_shard,
    label,
    listed_parts,
    packed_files,
    unpack_shard,
)
from mssearch.sim.factory import make_world

SMALL = ["command=train_grasp", "grasp_data.candidates=2", "grasp_data.heaps=[6]", "grasp_data.max_actions=1", "heap=6"]


def test_a_candidate_reexecuted_from_the_same_saved_state_gets_the_same_label() -> None:
    cfg = experiment_for(["heap=10"])
    world = make_world(cfg.world)
    try:
        world.new_trial(1234, 10)
        state = world.save_state()
        scene = observe(world, world.render(), cfg.world.min_target_pixels)
        planner = AntipodalGraspPlanner(cfg.setup.section("grasp"))
        rng = np.random.default_rng(0)
        candidates = [c for ooi in sorted(scene.masks) for c in planned_candidates(scene, ooi, planner, rng, 0)]
        candidates += sample_candidates(scene, sorted(scene.masks)[0], rng, 3, cfg.setup.section("grasp"))
        assert candidates
        poses = [world.pose(body)[0] for body in world.objects]
        first = [label(world, state, scene, candidate) for candidate in candidates]
        again = [label(world, state, scene, candidate) for candidate in reversed(candidates)][::-1]
        assert first == again
        assert any(outcome["lifted"] for outcome in first)  # the planner's grasps lift something here
        world.restore_state(state)  # and the heap is where it was saved
        assert all(np.allclose(world.pose(body)[0], pose, atol=1e-9) for body, pose in zip(world.objects, poses))
    finally:
        world.close()


def test_candidates_span_the_mask_and_the_analytic_checks_reject_some() -> None:
    cfg = experiment_for(["heap=10"])
    world = make_world(cfg.world)
    try:
        world.new_trial(1234, 10)
        scene = observe(world, world.render(), cfg.world.min_target_pixels)
        ooi = max(scene.masks, key=lambda body: scene.masks[body].sum())
        candidates = sample_candidates(scene, ooi, np.random.default_rng(0), 40, cfg.setup.section("grasp"))
        mask = scene.masks[ooi]
        assert len(candidates) == 40
        assert all(mask[int(round(c.centre_uv[1])), int(round(c.centre_uv[0]))] for c in candidates)
        assert all(0.0 < c.opening <= 0.0778 and c.pad_height < c.top for c in candidates)
        qualities = AntipodalGraspPlanner(cfg.setup.section("grasp")).qualities_at(
            scene, ooi, [(c.centre_uv, c.angle) for c in candidates]
        )
        assert min(qualities) == -1.0 and all(-1.0 <= q <= 1.0 for q in qualities)
    finally:
        world.close()


@pytest.mark.slow
def test_a_shard_resumes_after_a_kill_without_loss_or_double_counting(tmp_path: Path) -> None:
    one = collect_shard(experiment_for([*SMALL, "grasp_data.states=1"]), tmp_path / "shard")
    first = (one / "part_000000.npz").read_bytes()
    # Killed after writing part 1 but before listing it: the part is written again, and listed once.
    (one / "part_000001.npz").write_bytes(b"half a file")
    collect_shard(experiment_for([*SMALL, "grasp_data.states=2"]), one)
    entries = listed_parts(one)
    assert [entry["part"] for entry in entries] == ["part_000000.npz", "part_000001.npz"]
    assert (one / "part_000000.npz").read_bytes() == first
    # The same shard elsewhere gives the same data; a cut last manifest line is ignored.
    fresh = collect_shard(experiment_for([*SMALL, "grasp_data.states=2"]), tmp_path / "fresh")
    for name in ("part_000000.npz", "part_000001.npz"):
        ours, theirs = np.load(one / name), np.load(fresh / name)
        assert all(np.array_equal(ours[key], theirs[key]) for key in ours.files)
        assert len(ours["lifted"]) == next(e["candidates"] for e in entries if e["part"] == name)
    with open(one / MANIFEST, "a") as manifest:
        manifest.write('{"part": "part_0000')
    assert len(listed_parts(one)) == 2
    collect_shard(experiment_for([*SMALL, "grasp_data.states=3"]), one)  # resumes after the cut line
    assert [entry["part"] for entry in listed_parts(one)] == [f"part_{n:06d}.npz" for n in range(3)]


@pytest.mark.slow
def test_a_share_of_the_heaps_comes_from_pybullets_random_urdfs(tmp_path: Path) -> None:
    cfg = experiment_for([*SMALL, "grasp_data.states=2", "grasp_data.urdf_share=1.0"])
    entries = listed_parts(collect_shard(cfg, tmp_path))
    assert [entry["objects"] for entry in entries] == ["urdf", "urdf"]
    names = np.load(tmp_path / entries[0]["part"])["object"]
    assert len(names) and all(name.isdigit() for name in names)  # random_urdfs' folders are numbered


def test_tilted_candidates_are_labelled_with_their_lean_beside_the_top_down_ones(tmp_path: Path) -> None:
    cfg = experiment_for([*SMALL, "grasp_data.states=1", "grasp_data.tilted=2", "grasp_data.max_tilt_deg=25"])
    (entry,) = listed_parts(collect_shard(cfg, tmp_path))
    part = np.load(tmp_path / entry["part"])
    tilted = part["source"] == "tilted"
    assert tilted.any() and (part["source"] == "sampled").any()
    assert part["tilt"].shape == (len(part["lifted"]), 2)
    assert np.all(part["tilt"][~tilted] == 0.0)  # top-down
    assert np.all(np.abs(part["tilt"][tilted]) <= np.radians(25) + 1e-6) and np.any(part["tilt"][tilted] != 0.0)


def test_the_visible_target_gets_its_extra_candidates(tmp_path: Path) -> None:
    cfg = experiment_for(
        [*SMALL, "grasp_data.states=1", "grasp_data.tilted=1", "grasp_data.target_candidates=3", "grasp_data.seed=2"]
    )
    (entry,) = listed_parts(collect_shard(cfg, tmp_path))
    part = np.load(tmp_path / entry["part"])
    drawn = np.isin(part["source"], ["sampled", "tilted"])
    assert part["is_target"].any(), "a fresh heap of 6 shows its target"
    per_object = pd.Series(drawn).groupby(part["object"]).sum()
    (target,) = set(part["object"][part["is_target"]])
    assert per_object[target] == 2 + 1 + 2 * 3  # candidates, tilted, and 3 more of each
    assert set(per_object.drop(target)) <= {2 + 1}  # every other object: its 2 sampled and 1 tilted


def test_a_packed_shard_unpacks_to_the_same_parts_and_a_moved_state_is_left_out(tmp_path: Path) -> None:
    cfg = experiment_for([*SMALL, "grasp_data.states=2", "grasp_data.tilted=1"])
    shard = collect_shard(cfg, tmp_path / "shard")
    packed = shard / PACKED
    assert packed.is_file() and packed_files([tmp_path]) == []  # beside its manifest: its parts are there
    copy = tmp_path / "kept" / "shard_0.labels.npz"
    copy.parent.mkdir()
    copy.write_bytes(packed.read_bytes())
    assert packed_files([tmp_path]) == [copy.resolve()]
    assert copy.stat().st_size * 5 < sum(path.stat().st_size for path in shard.glob("part_*.npz"))
    rebuilt = unpack_shard(cfg, copy, tmp_path / "rebuilt")
    assert listed_parts(rebuilt) == listed_parts(shard)
    for entry in listed_parts(shard):
        ours, theirs = np.load(shard / entry["part"]), np.load(rebuilt / entry["part"])
        assert sorted(ours.files) == sorted(theirs.files)
        assert all(np.array_equal(ours[key], theirs[key]) for key in ours.files if key != "crop"), entry["part"]
        # The crops to float16 rounding: a pose set again differs from the settled one by about 1e-16 m.
        assert np.allclose(ours["crop"], theirs["crop"], atol=1e-3, rtol=0)
    # A state whose stored poses no longer give its crops (an object it has candidates on moved 3 mm) is left
    # out, the rest kept.
    with np.load(copy) as pack:
        arrays = {key: pack[key] for key in pack.files}
    body = arrays["body"][arrays["part"] == 0][0]
    (row,) = np.flatnonzero((arrays["pose_part"] == 0) & (arrays["poses"][:, 0] == body))
    arrays["poses"][row, 1] += 0.003
    np.savez_compressed(tmp_path / "moved.labels.npz", **arrays)
    moved = unpack_shard(cfg, tmp_path / "moved.labels.npz", tmp_path / "moved")
    assert [entry["part"] for entry in listed_parts(moved)] == ["part_000001.npz"]


def test_the_target_gets_the_proposing_networks_best_of_its_own_pool(tmp_path: Path) -> None:
    run1 = Path(__file__).parents[1] / "docs" / "grasp_training" / "run1" / "grasp_policy.pt"
    proposer = [f"grasp_data.policy={run1}", "grasp_data.proposals=8", "grasp_data.best=1"]
    target = ["grasp_data.target_best=5", "grasp_data.seed=2"]  # of a pool of 40
    cfg = experiment_for([*SMALL, "grasp_data.states=1", *proposer, *target])
    (entry,) = listed_parts(collect_shard(cfg, tmp_path))
    part = np.load(tmp_path / entry["part"])
    per_object = pd.Series(part["source"] == "proposed").groupby(part["object"]).sum()
    (name,) = set(part["object"][part["is_target"]])
    assert per_object[name] == 5 and set(per_object.drop(name)) == {1}

"""The physics world: camera geometry, heaps and their determinism, region queries, the URDF loader."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pybullet_data
import pytest

from mssearch.bench.sim import _push_from_behind
from mssearch.cli import experiment_for
from mssearch.sim import primitives
from mssearch.sim.cell import BinGeometry, WorkCell
from mssearch.sim.factory import make_world, object_set_for
from mssearch.sim.graspability import fits_open_hand, narrowest_grip, resting_directions
from mssearch.sim.gripper import PAD_GAP_OPEN
from mssearch.sim.objects import (
    ObjectKind,
    ObjectSet,
    ObjectSetError,
    Part,
    builtin_kinds,
    make_object_set,
    urdf_kinds,
)
from mssearch.sim.panda import top_down
from mssearch.sim.world import World
from mssearch.spec import WorldSpec

KINDS = {kind.name: kind for kind in builtin_kinds()}
RANDOM_URDFS = Path(pybullet_data.getDataPath()) / "random_urdfs"


def test_builtin_set_has_ycb_kinds_with_real_sizes() -> None:
    assert len(KINDS) >= 20
    for name in (
        "cracker_box",
        "sugar_box",
        "pudding_box",
        "gelatin_box",
        "tomato_soup_can",
        "potted_meat_can",
        "tuna_fish_can",
        "mustard_bottle",
        "bleach_cleanser",
        "apple",
        "orange",
        "lemon",
        "pear",
        "banana",
        "tennis_ball",
        "baseball",
        "foam_brick",
        "wood_block",
        "mug",
        "bowl",
    ):
        assert name in KINDS
    np.testing.assert_allclose(np.sort(2 * KINDS["cracker_box"].half_extents), [0.060, 0.158, 0.210], atol=1e-6)
    np.testing.assert_allclose(2 * KINDS["tomato_soup_can"].half_extents, [0.066, 0.066, 0.101], atol=1e-6)
    assert 0.17 < 2 * KINDS["banana"].half_extents.max() < 0.21
    assert 0.150 < 2 * KINDS["bowl"].half_extents[0] < 0.17


NOT_TARGETS = {"wood_block", "master_chef_can"}


def test_the_kinds_that_may_be_targets_follow_from_their_shapes() -> None:
    graspable = object_set_for(experiment_for([]).world)
    assert graspable.targets == frozenset(KINDS) - NOT_TARGETS
    width, depth = PAD_GAP_OPEN - 0.003, 0.03
    # 85 mm across whichever face it lies on; 102 mm across upright, 90 mm at 30 mm below the top lying down.
    assert all(not fits_open_hand(KINDS[name], width, depth) for name in NOT_TARGETS)
    assert fits_open_hand(KINDS["tuna_fish_can"], width, depth)  # 85 mm across, but 33 mm tall on its side
    assert narrowest_grip(KINDS["tuna_fish_can"], depth) == pytest.approx(0.033, abs=1e-3)
    # A ball 76 mm across is 74.3 mm across 30 mm below its top, 76 mm whole; a bowl's wall fits, the bowl does not.
    ball = ObjectKind("ball", 1.0, (1, 1, 1, 1), (Part("sphere", (0.076, 0.0, 0.0)),))
    assert fits_open_hand(ball, width, depth) and not fits_open_hand(ball, width, 0.04)
    assert fits_open_hand(KINDS["bowl"], width, depth) and narrowest_grip(KINDS["bowl"], 0.1) < 0.04
    block = ObjectKind("block", 1.0, (1, 1, 1, 1), (Part("box", (0.090, 0.090, 0.200)),))
    slab = ObjectKind("slab", 1.0, (1, 1, 1, 1), (Part("box", (0.070, 0.090, 0.200)),))
    assert not fits_open_hand(block, width, depth) and fits_open_hand(slab, width, depth)
    # A box rests on its six faces only, never balanced on an edge or a corner.
    poses = resting_directions(slab)
    assert len(poses) == 6 and all(np.isclose(np.abs(pose).max(), 1.0) for pose in poses)


def test_targets_are_uniform_over_the_graspable_kinds_and_other_draws_keep_their_heap() -> None:
    graspable = object_set_for(experiment_for([]).world)
    everything = object_set_for(experiment_for(["objects.targets=[all]"]).world)
    assert everything.targets is None and graspable.targets == frozenset(KINDS) - NOT_TARGETS
    counts: dict[str, int] = {}
    moved = 0
    for seed in range(600):
        old = [k.name for k in everything.draw(np.random.default_rng(seed), 20)]
        new = [k.name for k in graspable.draw(np.random.default_rng(seed), 20)]
        assert sorted(old) == sorted(new) and new[0] not in NOT_TARGETS
        if old[0] in NOT_TARGETS:
            moved += 1
            assert new == [new[0]] + [name for name in old if name != new[0]]  # the others keep their order
        else:
            assert new == old
        counts[new[0]] = counts.get(new[0], 0) + 1
    assert 20 < moved < 70  # 2 of 29 first draws, about 41 of 600
    assert set(counts) == graspable.targets and max(counts.values()) < 3 * min(counts.values())


def test_target_list_errors_name_the_value() -> None:
    object_set = make_object_set("builtin")
    assert object_set.with_targets(["apple", "mug"]).targets == {"apple", "mug"}
    with pytest.raises(ObjectSetError, match="objects.targets=appel: not a kind.*valid: all or names"):
        object_set.with_targets(["appel", "mug"])
    with pytest.raises(ValueError, match="has no kind that may be a target"):
        ObjectSet(object_set.kinds, frozenset()).draw(np.random.default_rng(0), 5)


def test_a_short_target_list_puts_a_target_in_every_heap() -> None:
    # objects.targets=[mug]: most heaps of 5 from 29 kinds draw no mug; the last kind drawn gives way to one.
    mugs = make_object_set("builtin").with_targets(["mug"])
    everything = mugs.with_targets(["all"])
    replaced = 0
    for seed in range(60):
        heap = [kind.name for kind in mugs.draw(np.random.default_rng(seed), 5)]
        assert heap[0] == "mug" and len(set(heap)) == 5
        assert heap == [kind.name for kind in mugs.draw(np.random.default_rng(seed), 5)]  # a seed is a heap
        drawn = [kind.name for kind in everything.draw(np.random.default_rng(seed), 5)]
        if "mug" not in drawn:
            replaced += 1
            assert heap[1:] == drawn[:4]  # the first four drawn keep their order
    assert replaced > 40  # about 5 of 6 heaps of 5 draw no mug


def test_deprojection_matches_ray_casts_within_3mm(world: World) -> None:
    world.new_trial(seed=11, heap=10)
    frame = world.render()
    camera, p = world.camera, world.physics.p
    rng = np.random.default_rng(0)
    rows = rng.integers(40, camera.height - 40, size=60)
    cols = rng.integers(40, camera.width - 40, size=60)
    errors = []
    for v, u in zip(rows, cols):
        point = camera.deproject(u, v, frame.depth[v, u])
        direction = point - camera.position
        far = camera.position + direction / np.linalg.norm(direction) * 2.0
        hit = p.rayTest(camera.position.tolist(), far.tolist())[0]
        if hit[0] >= 0:
            errors.append(np.linalg.norm(np.array(hit[3]) - point))
    assert len(errors) > 50
    # Depth edges give the largest errors; the median must be sub-millimetre.
    assert np.median(errors) < 0.001
    assert np.percentile(errors, 90) < 0.003


def test_projection_inverts_deprojection(world: World) -> None:
    uv = np.array([[10.0, 20.0], [320.0, 239.0], [600.0, 470.0]])
    points = world.camera.deproject(uv[:, 0], uv[:, 1], np.array([0.4, 0.5, 0.6]))
    projected, depth = world.camera.project(points)
    np.testing.assert_allclose(projected, uv, atol=1e-9)
    np.testing.assert_allclose(depth, [0.4, 0.5, 0.6], atol=1e-9)


def test_same_seed_same_heap_other_seed_other_heap(world: World, cfg) -> None:
    first = world.new_trial(seed=5, heap=10)
    again = world.new_trial(seed=5, heap=10)
    fresh = World(cfg.world.cell, object_set_for(cfg.world))
    try:
        elsewhere = fresh.new_trial(seed=5, heap=10)
    finally:
        fresh.close()
    other = world.new_trial(seed=6, heap=10)
    poses = [state.position + state.orientation for state in first.objects]
    assert poses == [state.position + state.orientation for state in again.objects]
    assert poses == [state.position + state.orientation for state in elsewhere.objects]
    assert first.target_name == again.target_name
    assert [s.name for s in other.objects] != [s.name for s in first.objects] or not np.allclose(
        poses, [s.position + s.orientation for s in other.objects]
    )


def test_heaps_draw_distinct_objects_and_stay_in_the_bin(world: World) -> None:
    total = outside = 0
    for seed in range(4):
        trial = world.new_trial(seed=100 + seed, heap=20)
        names = [state.name for state in trial.objects]
        assert len(set(names)) == 20
        assert trial.target_name in names
        assert trial.settle_steps <= round(world.config.settle_max_seconds / world.config.time_step)
        total += len(names)
        outside += len(trial.outside_bin)
        assert world.faults() == []
    assert outside / total <= 0.05


def test_visible_masks_match_segmentation(world: World) -> None:
    world.new_trial(seed=8, heap=10)
    frame = world.render()
    masks = world.visible_masks(frame)
    areas = world.visible_areas(frame)
    assert set(masks) == set(world.objects)
    assert all(int(masks[body].sum()) == areas[body] for body in masks)
    assert sum(areas.values()) > 0.1 * frame.segmentation.size


def _whole_render(world: World, hidden: list[int]):
    with world.hidden(hidden):
        return world.camera.render(world.physics)


def test_a_frame_renders_what_moves_over_the_static_scene_and_equals_the_whole_render(world: World) -> None:
    """The static layer (table, bins, drop region) merged with a render of what moves gives the depth and
    segmentation of rendering everything at once: in a heap, after a push, with objects in the secondary bin and
    the drop region, and with the arm in view. A stale layer, a wrong tie rule or a body left hidden would show."""

    def check(hide_robot: bool) -> None:
        frame = world.render(hide_robot=hide_robot)
        whole = _whole_render(world, [world.panda.body] if hide_robot else [])
        np.testing.assert_array_equal(frame.segmentation, whole.segmentation)
        np.testing.assert_array_equal(frame.depth, whole.depth)
        assert (frame.rgb != whole.rgb).any(axis=2).mean() < 1e-4  # colour: a pixel in 10,000 may shade otherwise

    for seed in (3, 4):
        world.new_trial(seed=seed, heap=20)
        check(hide_robot=True)
        top = max(world.objects_in_bin(), key=lambda body: world.aabb(body)[1][2])
        primitives.push(world, *_push_from_behind(world, top))
        check(hide_robot=True)
    region = world.drop_region.centre
    secondary = world.secondary_bin.inner.centre
    world.arrange(
        [
            (KINDS["tomato_soup_can"], [*region, 0.06], [0, 0, 0, 1]),
            (KINDS["cracker_box"], [*secondary, 0.08], [0, 0, 0, 1]),
            (KINDS["mug"], [0.5, 0.0, 0.08], [0, 0, 0, 1]),
        ]
    )
    world.panda.set_joints(world.panda.inverse_kinematics([0.5, 0.05, 0.25], top_down(0.0))[0])
    check(hide_robot=True)
    check(hide_robot=False)
    assert (world.render(hide_robot=False).segmentation == world.panda.body).any()  # the arm is in view


def test_region_queries(world: World) -> None:
    region_centre = (world.drop_region.low + world.drop_region.high) / 2.0
    world.arrange([(KINDS["tomato_soup_can"], [*region_centre, 0.06], [0, 0, 0, 1])])
    assert world.target_in_drop_region() and not world.target_left_bin() and not world.in_bin(world.target)
    world.arrange([(KINDS["tomato_soup_can"], [0.5, 0.0, 0.1], [0, 0, 0, 1])])
    assert world.in_bin(world.target) and not world.target_in_drop_region() and not world.target_left_bin()
    world.arrange([(KINDS["tomato_soup_can"], [0.2, -0.5, 0.06], [0, 0, 0, 1])])
    assert world.target_left_bin() and not world.target_in_drop_region()


def test_urdf_folder_loader_builds_heaps_from_random_urdfs() -> None:
    kinds = urdf_kinds(RANDOM_URDFS)
    assert len(kinds) == 1000 and kinds[0].name == "000"
    subset = ObjectSet(kinds[:30])
    world = World(WorkCell(), subset)
    try:
        world.check_objects()
        trial = world.new_trial(seed=1, heap=12)
        assert len(trial.objects) == 12 and len(trial.outside_bin) <= 1
    finally:
        world.close()


def test_urdf_loader_errors_name_the_folder_and_the_file(tmp_path: Path) -> None:
    with pytest.raises(ObjectSetError, match="no subfolder"):
        urdf_kinds(tmp_path)
    with pytest.raises(ObjectSetError, match="not a folder"):
        urdf_kinds(tmp_path / "missing")
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "broken.urdf").write_text(
        "<robot name='x'><link name='a'><visual><geometry>"
        "<mesh filename='nowhere.obj'/></geometry></visual></link><oops></robot>"
    )
    world = World(WorkCell(), ObjectSet(urdf_kinds(tmp_path)))
    try:
        with pytest.raises(ObjectSetError, match="broken.urdf"):
            world.check_objects()
    finally:
        world.close()


def testrandom_quaternions_are_unit() -> None:
    from mssearch.sim.world import random_quaternion

    rng = np.random.default_rng(0)
    for _ in range(20):
        assert math.isclose(float(np.linalg.norm(random_quaternion(rng))), 1.0, rel_tol=1e-9)


def test_a_heap_whose_target_settles_outside_the_bin_is_built_again_from_the_same_seed() -> None:
    # Walls 15 mm high and objects dropped from 25 cm: in heap 1 of 8 the target rolls out of the bin.
    cell = replace(WorkCell(), bin=BinGeometry(wall_height=0.015), spawn_height=0.25)
    world = make_world(WorldSpec(cell=cell))
    try:
        trial = world.new_trial(seed=1, heap=8)
        assert trial.rebuilds == 1 and world.in_bin(world.target)
        poses = [state.position for state in trial.objects]
        again = world.new_trial(seed=1, heap=8)
        assert again.rebuilds == 1 and [state.position for state in again.objects] == poses
        world._build_heap(1, 8, 0)  # the seed's first stream, the heap every earlier version built
        assert not world.in_bin(world.target)
        assert world.new_trial(seed=0, heap=8).rebuilds == 0
    finally:
        world.close()

"""Grasp planner, FSP, object ranking and the heuristic ASP."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from mssearch.config import GraspConfig
from mssearch.perception.masks import Perception
from mssearch.perception.scene import SceneObservation, observe
from mssearch.policies import grasp as grasp_module
from mssearch.policies.fsp import FreeSpacePushPolicy
from mssearch.policies.geometry import hand_clear_of_bin
from mssearch.policies.grasp import AntipodalGraspPlanner, _Context
from mssearch.policies.hierarchy import HeuristicAsp, HierarchicalPolicy, TieOrder, rank_objects
from mssearch.sim import primitives
from mssearch.sim.objects import builtin_kinds
from mssearch.sim.world import World

KINDS = {kind.name: kind for kind in builtin_kinds()}


def _yaw(angle: float) -> list[float]:
    return [0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]


def _scene(world: World) -> SceneObservation:
    return observe(world, world.render(), 50)


def test_grasp_on_an_isolated_box_has_high_quality_and_lifts_it(world: World, cfg) -> None:
    world.arrange([(KINDS["sugar_box"], [0.5, 0.05, 0.12], _yaw(0.4))])
    plan = AntipodalGraspPlanner(cfg.setup.section("grasp")).plan(_scene(world), world.target)
    assert plan is not None and 0.5 <= plan.quality <= 1.0
    # The planned width is the box's narrow side (38 mm lying, or 89 mm standing is too wide) plus margins.
    assert 0.03 < plan.width <= 0.0778
    outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
    assert outcome.lifted and outcome.delivered and outcome.destination == "drop_region"


def test_a_thin_object_lying_flat_is_grasped(world: World, cfg) -> None:
    # The marker lies 18 mm high: the pads' centre cannot go 12 mm below its top (it stays 12 mm above the
    # floor), but the fingertips pass its mid-height, which is where it is widest.
    lying = [math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)]
    world.arrange([(KINDS["large_marker"], [0.5, 0.0, 0.04], lying)])
    plan = AntipodalGraspPlanner(cfg.setup.section("grasp")).plan(_scene(world), world.target)
    assert plan is not None and plan.quality > 0.0
    outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
    assert outcome.lifted and outcome.destination == "drop_region"


def test_object_wider_than_the_gripper_has_no_grasp(world: World, cfg) -> None:
    world.arrange([(KINDS["master_chef_can"], [0.5, 0.0, 0.1], _yaw(0.0))])  # 102 mm across, standing
    assert AntipodalGraspPlanner(cfg.setup.section("grasp")).plan(_scene(world), world.target) is None


def test_a_box_lying_flat_that_leaves_3_mm_of_the_open_pads_is_grasped(
    world: World, cfg, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The gelatin box lies on its 85 x 73 mm face: 73 mm fits the 77.8 mm pads with FIT_MARGIN's 3 mm to spare,
    # not with 6 mm; the pads open fully and lift it.
    flat = [0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)]  # its 28 mm side up
    world.arrange([(KINDS["gelatin_box"], [0.5, 0.0, 0.04], flat)])
    assert world.pose(world.target)[0][2] < world.bin.floor_top + 0.02
    scene = _scene(world)
    with monkeypatch.context() as patch:
        patch.setattr(grasp_module, "FIT_MARGIN", 0.006)
        assert AntipodalGraspPlanner(cfg.setup.section("grasp")).plan(scene, world.target) is None
    plan = AntipodalGraspPlanner(cfg.setup.section("grasp")).plan(scene, world.target)
    assert plan is not None and plan.width == pytest.approx(0.0778)
    outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
    assert outcome.lifted and outcome.delivered


def test_a_standing_mug_is_grasped_by_its_handle(world: World, cfg, monkeypatch: pytest.MonkeyPatch) -> None:
    # The mug is 80 mm across, wider than the open pads; its handle (12 mm thick, out to 67 mm from the axis along
    # +x here) is the only part its outer contacts fit, and only the thin-part centres reach it (or the rim's pass).
    world.arrange([(KINDS["mug"], [0.5, 0.0, 0.07], _yaw(0.0))])
    scene = _scene(world)
    with monkeypatch.context() as patch:  # the deep centres alone, no rim pass
        patch.setattr(grasp_module, "THIN_CENTRES", 0)
        patch.setattr(grasp_module, "RIM_DEPTH", math.inf)
        assert AntipodalGraspPlanner(cfg.setup.section("grasp")).plan(scene, world.target) is None
    plan = AntipodalGraspPlanner(cfg.setup.section("grasp")).plan(scene, world.target)
    assert plan is not None
    position, _ = world.pose(world.target)
    assert math.dist(plan.centre[:2], position[:2]) > 0.045  # beyond the body's 40 mm radius: on the handle
    assert plan.width < 0.04  # across the handle's thickness, not the body
    outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
    assert outcome.lifted and outcome.delivered


def test_a_standing_bowl_is_grasped_by_its_rim_with_one_finger_inside(
    world: World, cfg, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The bowl is 159 mm across at its rim: no outer contacts fit the open pads. Its inside lies up to 45 mm below
    # the rim, so the planner also plans on the rim (the mask less that cavity), and the pads close across the
    # 6 mm wall, one finger down inside.
    world.arrange([(KINDS["bowl"], [0.5, 0.0, 0.06], _yaw(0.3))])
    scene = _scene(world)
    with monkeypatch.context() as patch:  # outer contacts only: no cavity is that deep
        patch.setattr(grasp_module, "RIM_DEPTH", math.inf)
        assert AntipodalGraspPlanner(cfg.setup.section("grasp")).plan(scene, world.target) is None
    plan = AntipodalGraspPlanner(cfg.setup.section("grasp")).plan(scene, world.target)
    assert plan is not None and plan.quality > 0.0
    position, _ = world.pose(world.target)
    assert 0.06 < math.dist(plan.centre[:2], position[:2]) < 0.08  # on the rim (its inner radius is 73.5 mm)
    assert plan.width < 0.04  # across the wall, not the bowl
    outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
    assert outcome.lifted and outcome.delivered


def _height_scene(heights: np.ndarray) -> SceneObservation:
    """A synthetic scene at 1 mm per px whose height map is ``heights`` (m) on a floor at 0."""
    return dataclasses.replace(
        _synthetic_scene({}, target=None), depth=np.full(heights.shape, 0.001, np.float32), heights=heights
    )


def solid_part(scene: SceneObservation, mask: np.ndarray, rim_depth: float, min_area: float) -> np.ndarray | None:
    return _Context(scene, mask, GraspConfig()).solid_part(rim_depth, min_area)


def test_the_solid_part_removes_a_hollow_but_not_a_dome_or_a_slope() -> None:
    rows, cols = np.ogrid[:120, :120]
    radius = np.hypot(rows - 60, cols - 60)
    mask = radius <= 40
    # A cup: a 10 px wall 50 mm high around a floor 10 mm high.
    cup = np.where(mask, np.where(radius > 30, 0.05, 0.01), 0.0)
    solid = solid_part(_height_scene(cup), mask, rim_depth=0.01, min_area=0.02 * 0.012)
    assert solid is not None
    assert np.array_equal(solid, mask & (radius > 30))  # the wall, not the inside
    # A cup whose inside is 5 mm deep: below rim_depth it is not a cavity; one too narrow for a fingertip neither.
    assert (
        solid_part(_height_scene(np.where(mask, np.where(radius > 30, 0.015, 0.01), 0.0)), mask, 0.01, 2.4e-4) is None
    )
    narrow = np.where(mask, np.where(radius > 5, 0.05, 0.01), 0.0)  # 80 mm^2 inside
    assert solid_part(_height_scene(narrow), mask, 0.01, 2.4e-4) is None
    # A dome and a tilted box are convex: the closing leaves them as they are.
    dome = np.where(mask, np.sqrt(np.clip(40.0**2 - radius**2, 0.0, None)) * 0.001, 0.0)
    assert solid_part(_height_scene(dome), mask, 0.01, 2.4e-4) is None
    assert solid_part(*_ramp_scene(70, rise=0.04), 0.01, 2.4e-4) is None


def test_thin_centres_lie_on_the_parts_narrower_than_the_hand() -> None:
    # A 60 px disc with a 10 x 30 px bar on its right; at 1 mm per px, a 40 mm opening fits only the bar.
    mask = np.zeros((100, 140), dtype=bool)
    rows, cols = np.ogrid[:100, :140]
    mask[(rows - 50) ** 2 + (cols - 50) ** 2 <= 30**2] = True
    mask[45:55, 78:110] = True
    scene = dataclasses.replace(
        _synthetic_scene({}, target=None), depth=np.full(mask.shape, 0.001, np.float32), heights=np.zeros(mask.shape)
    )
    context = _Context(scene, mask, GraspConfig())
    assert math.isclose(context.metres_per_pixel, 0.001, rel_tol=1e-6)
    centres = context.thin_centres(8, max_width=0.04, spacing=0.008)
    assert 2 <= len(centres) <= 4  # the bar's 28 px beyond the disc hold three or four centres 8 px apart
    assert all(80 <= u <= 110 and 46 <= v <= 54 for u, v in centres)
    assert all(math.dist(a, b) >= 8 for i, a in enumerate(centres) for b in centres[i + 1 :])
    # No part too wide for a 0.2 m opening: the deep centres already cover the mask, none are added.
    assert context.thin_centres(8, max_width=0.2, spacing=0.008) == []


def _ramp_scene(length: int, rise: float) -> tuple[SceneObservation, np.ndarray]:
    """A box ``length`` x 30 px at 1 mm per px, centred on (u, v) = (79.5, 39.5), whose top rises ``rise`` (m) from
    20 mm along u, on a floor at 0."""
    mask = np.zeros((80, 160), dtype=bool)
    start = 80 - length // 2
    mask[25:55, start : start + length] = True
    heights = np.zeros(mask.shape)
    heights[mask] = np.broadcast_to(0.02 + rise * (np.arange(length) + 0.5) / length, (30, length)).ravel()
    scene = dataclasses.replace(
        _synthetic_scene({}, target=None),
        depth=np.full(mask.shape, 0.001, np.float32),
        heights=heights,
        wall_height=-1.0,  # no bin walls to check against (they need the camera's deprojection)
    )
    return scene, mask


def test_the_hand_centres_on_the_slice_of_a_tilted_top_that_reaches_the_pads(monkeypatch: pytest.MonkeyPatch) -> None:
    # A 40 mm box whose top rises 40 mm along u: the pads' centre goes 30 mm below its highest point, where only
    # the upper 30 mm of the axis reach, centred 5 mm up the slope from the contacts' midpoint. The hand moves there
    # and opens to clear both contacts (2 x 25 mm); without the check it stays on the midpoint, and the first pad
    # to touch would push the box over.
    centre, along, across = np.array([79.5, 39.5]), 0.0, math.pi / 2
    config = GraspConfig(friction=1.0)
    planner = AntipodalGraspPlanner(config)

    class Unchecked:  # the same planner with the slice check off: the hand always on the contacts' midpoint
        @staticmethod
        def _evaluate(*args: object) -> object:
            with monkeypatch.context() as patch:
                patch.setattr(grasp_module, "MAX_OFFSET", math.inf)
                return planner._evaluate(*args)

    checked, unchecked = planner, Unchecked()
    scene, mask = _ramp_scene(40, rise=0.04)
    context = _Context(scene, mask, config)
    before, after = unchecked._evaluate(context, centre, along, 1.0), checked._evaluate(context, centre, along, 1.0)
    moved = after.centre_uv[0] - before.centre_uv[0]  # px = mm; the images' pixel grid blurs it by a pixel
    assert moved == pytest.approx(5, abs=1) and after.centre_uv[1] == before.centre_uv[1]
    assert after.width == pytest.approx(before.width + 2 * moved * 0.001)
    assert after.shift == pytest.approx(moved / 40) and after.pad_height == pytest.approx(before.pad_height)
    # Across the slope the slice is the whole axis; a flat top is centred: neither moves.
    for plain, angle in ((context, across), (_Context(*_ramp_scene(40, rise=0.0), config), along)):
        candidate = checked._evaluate(plain, centre, angle, 1.0)
        assert candidate.shift == 0.0
        assert candidate.centre_uv == pytest.approx(unchecked._evaluate(plain, centre, angle, 1.0).centre_uv)
    # 70 mm long, the slice is 8.5 mm off: clearing both contacts from its middle needs 87 mm, more than the hand.
    context = _Context(*_ramp_scene(70, rise=0.04), config)
    assert unchecked._evaluate(context, centre, along, 1.0) is not None
    assert checked._evaluate(context, centre, along, 1.0) is None


def _evaluated_in_one_batch(
    planner: AntipodalGraspPlanner, context: _Context, centres: np.ndarray, angles: list, frictions: list
) -> list:
    """The batch's feasible candidates, each checked to equal the same candidate evaluated alone."""
    batch = planner._evaluate_many(context, centres, angles, frictions)
    for index, found in enumerate(batch):
        alone = planner._evaluate(context, centres[index], angles[index], frictions[index])
        assert (alone is None) == (found is None)
        if alone is not None:
            for name, value in vars(alone).items():
                assert np.array_equal(value, getattr(found, name)), name
    return [found for found in batch if found is not None]


def test_candidates_evaluated_in_one_batch_are_those_evaluated_one_at_a_time(world: World, cfg) -> None:
    """The planner evaluates its candidates in batches whose rays are padded to the longest: a candidate's result
    must not depend on the others in its batch (a padding or masking slip would make it so)."""
    world.new_trial(seed=21, heap=12)
    scene = _scene(world)
    planner = AntipodalGraspPlanner(cfg.setup.section("grasp"))
    rng = np.random.default_rng(0)
    found = []
    for mask in scene.masks.values():
        rows, cols = np.nonzero(mask)
        picks = rng.integers(len(rows), size=80)
        centres = np.stack([cols[picks], rows[picks]], axis=1) + rng.uniform(-0.5, 0.5, (80, 2))
        angles, frictions = list(rng.uniform(0.0, math.pi, 80)), list(rng.uniform(0.4, 1.0, 80))
        found += _evaluated_in_one_batch(
            planner, _Context(scene, mask, cfg.setup.section("grasp")), centres, angles, frictions
        )
    low = [
        c
        for c in found
        if c.pad_height + grasp_module.HAND_ABOVE_TOOL < scene.wall_height + cfg.setup.section("grasp").clearance
    ]
    assert len(found) >= 30 and low  # feasible candidates, some with the hand below the walls' top
    # A tilted box (the hand re-centres on the slice of its top that reaches the pads) beside a flat one.
    config = GraspConfig(friction=1.0)
    planner = AntipodalGraspPlanner(config)
    for rise in (0.04, 0.0):
        context = _Context(*_ramp_scene(40, rise=rise), config)
        centres = np.array([79.5, 39.5]) + rng.uniform(-4.0, 4.0, (30, 2))
        found = _evaluated_in_one_batch(planner, context, centres, list(rng.normal(0.0, 0.3, 30)), [1.0] * 30)
        assert len(found) >= 10 and (any(c.shift != 0.0 for c in found) == (rise > 0))


def test_grasp_qualities_lie_in_range_on_a_heap(world: World, cfg) -> None:
    world.new_trial(seed=21, heap=12)
    scene = _scene(world)
    planner = AntipodalGraspPlanner(cfg.setup.section("grasp"))
    qualities = [plan.quality for ooi in scene.masks if (plan := planner.plan(scene, ooi)) is not None]
    assert qualities and all(0.0 <= q <= 1.0 for q in qualities)


def test_fsp_pushes_towards_the_free_side(world: World, cfg) -> None:
    """Clutter along the bin's +y side: the OOI in the middle is pushed towards -y."""
    clutter = [
        (KINDS[name], [x, 0.19, 0.12], _yaw(math.pi / 2))
        for name, x in (("cracker_box", 0.40), ("sugar_box", 0.56), ("bleach_cleanser", 0.66))
    ]
    world.arrange([(KINDS["tomato_soup_can"], [0.5, 0.0, 0.08], _yaw(0.0)), *clutter])
    plan = FreeSpacePushPolicy(cfg.setup.section("fsp")).plan(_scene(world), world.target)
    assert plan is not None and 0.0 <= plan.quality <= 1.0
    assert math.sin(plan.direction) < -0.7
    assert plan.start[1] > world.pose(world.target)[0][1]  # starts behind the OOI, on the clutter side


def _synthetic_scene(areas: dict[int, int], target: int | None) -> SceneObservation:
    masks = {body: np.ones((2, 2), dtype=bool) for body in areas}
    return SceneObservation(
        rgb=np.zeros((2, 2, 3), np.uint8),
        depth=np.ones((2, 2), np.float32),
        perception=Perception(masks, areas, target),
        bin_bottom=np.ones((2, 2), bool),
        heights=np.zeros((2, 2)),
        fx=1.0,
        camera_height=1.0,
        floor_height=0.0,
        wall_height=0.1,
        bin_low=np.zeros(2),
        bin_high=np.ones(2),
        deproject=None,
    )


def test_ranking_puts_a_known_target_first_then_largest_areas() -> None:
    scene = _synthetic_scene({4: 100, 5: 300, 6: 200, 7: 300}, target=6)
    assert rank_objects(scene) == [6, 5, 7, 4]
    assert rank_objects(_synthetic_scene({4: 100, 5: 300}, target=None)) == [5, 4]


def test_equal_areas_are_ordered_by_the_episode_seed_not_by_body_id() -> None:
    scene = _synthetic_scene({body: 200 for body in range(1, 9)} | {9: 50, 10: 900}, target=None)
    orders = {seed: rank_objects(scene, TieOrder(seed)) for seed in range(6)}
    for order in orders.values():
        assert order[0] == 10 and order[-1] == 9  # areas still decide first
        assert sorted(order[1:-1]) == list(range(1, 9))
    assert len({tuple(order) for order in orders.values()}) > 1  # the seed decides the ties ...
    assert all(order[1:-1] != list(range(1, 9)) for order in orders.values())  # ... not the body id
    assert rank_objects(scene, TieOrder(3)) == orders[3]  # the same seed, the same order
    assert rank_objects(scene) == [10, *range(1, 9), 9]  # outside an episode: by body id
    policy = HierarchicalPolicy(grasp_policy=None, push_policy=None, asp=HeuristicAsp(0.5, 0.5))
    policy.begin_episode(4)
    assert policy.rank(scene) == orders[4]


@pytest.mark.parametrize(
    "q_grasp, q_push, expected",
    [(0.25, 0.9, "grasp"), (0.2499, 0.3, "push"), (0.2499, 0.2999, "skip"), (-1.0, -1.0, "skip"), (1.0, -1.0, "grasp")],
)
def test_heuristic_asp_at_its_thresholds(q_grasp: float, q_push: float, expected: str) -> None:
    assert HeuristicAsp(0.25, 0.3).select(None, 0, q_grasp, q_push) == expected


def test_the_default_heuristic_takes_every_feasible_grasp_and_never_an_infeasible_one() -> None:
    from mssearch.cli import experiment_for
    from mssearch.policies.setups import heuristic_asp

    asp = heuristic_asp(experiment_for(["setup.grasp=analytic"]).setup.heuristic)
    assert asp.select(None, 0, 0.0, 0.9) == "grasp"  # a feasible grasp of quality 0 still lifts more often than not
    assert asp.select(None, 0, -1.0, 0.9) == "push"  # -1: no feasible grasp
    assert asp.select(None, 0, -1.0, -1.0) == "skip"
    # the learned grasp's quality is P(lift): its own threshold is 0.5 unless asp.grasp_threshold says otherwise
    assert heuristic_asp(experiment_for(["setup.grasp=learned"]).setup.heuristic).select(None, 0, 0.45, 0.9) == "push"
    assert (
        heuristic_asp(
            experiment_for(["setup.grasp=learned", "asp.grasp_threshold=0.4"]).setup.heuristic
        ).grasp_threshold
        == 0.4
    )


class _Fixed:
    def __init__(self, plan: object) -> None:
        self.value = plan

    def plan(self, scene: object, ooi: int) -> object:
        return self.value

    def select(self, scene: object, ooi: int, q_grasp: float, q_push: float) -> str:
        return "push"


def test_an_infeasible_choice_becomes_skip() -> None:
    policy = HierarchicalPolicy(grasp_policy=_Fixed(None), push_policy=_Fixed(None), asp=_Fixed(None))
    decision = policy.decide(None, 3)
    assert decision.action == "skip" and decision.q_grasp == -1.0 and decision.q_push == -1.0


def _bin_scene() -> SceneObservation:
    """The default bin's geometry (inner box x 0.3-0.7, y -0.25-0.25 m, walls' top at 0.14 m), nothing else."""
    return dataclasses.replace(
        _synthetic_scene({}, target=None),
        floor_height=0.02,
        wall_height=0.14,
        bin_low=np.array([0.3, -0.25]),
        bin_high=np.array([0.7, 0.25]),
    )


def test_fingers_below_the_walls_top_must_stay_in_the_bin() -> None:
    scene = _bin_scene()
    outwards = ((0.5, 0.20), (0.5, 0.30))  # a 10 cm push through the +y wall
    # The hand's body (3.5 cm above the tool) clears the walls, the fingertips (1.1 cm below it) do not.
    assert not hand_clear_of_bin(scene, outwards, 0.0, 0.12)
    assert hand_clear_of_bin(scene, outwards, 0.0, 0.16)  # fingertips above the walls' top
    assert hand_clear_of_bin(scene, ((0.5, 0.20), (0.5, 0.10)), 0.0, 0.12)  # inwards


def test_a_low_hand_must_fit_between_the_walls() -> None:
    scene = _bin_scene()
    path = ((0.50, 0.0), (0.60, 0.0))
    assert not hand_clear_of_bin(scene, path, 0.0, 0.05)  # closing axis along x: 0.60 + 0.104 > 0.7
    assert hand_clear_of_bin(scene, path, math.pi / 2, 0.05)  # across the push: the hand's 2 cm thickness fits
    assert not hand_clear_of_bin(scene, ((0.5, 0.0), (0.695, 0.0)), math.pi / 2, 0.05)  # ... but not here


def test_the_hand_body_is_left_to_physics_by_default(world: World, cfg) -> None:
    # A golf ball ringed by four standing soup cans (101 mm tall, 70 mm away): the open fingers fit between them,
    # the 208 mm hand above the fingers does not, at any closing angle.
    upright = [0.0, 0.0, 0.0, 1.0]
    ring = [
        (KINDS["tomato_soup_can"], [0.5 + 0.07 * math.cos(a), 0.07 * math.sin(a), 0.08], upright)
        for a in (0, 1.5708, 3.1416, 4.7124)
    ]
    world.arrange([(KINDS["golf_ball"], [0.5, 0.0, 0.05], upright), *ring])
    scene = _scene(world)
    plan = AntipodalGraspPlanner(cfg.setup.section("grasp")).plan(scene, world.target)  # the hand's body is not checked
    assert plan is not None
    outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
    assert outcome.lifted and outcome.delivered  # the hand pressed the cans aside and took the ball
    assert all(world.in_bin(body) for body in world.objects if body != world.target)


def test_the_grasp_crop_turns_the_closing_axis_onto_its_rows_at_a_fixed_metric_scale() -> None:
    from mssearch.policies.learned.observations import GRASP_CROP, grasp_crop

    # A 10 mm wide, 40 mm high bar at 1 mm per px, running along image angle 0.6 rad through (90, 90).
    rows, cols = np.mgrid[:180, :180]
    along = np.array([math.cos(0.6), math.sin(0.6)])
    offset_across = np.abs(-(cols - 90) * along[1] + (rows - 90) * along[0])
    offset_along = np.abs((cols - 90) * along[0] + (rows - 90) * along[1])
    bar = (offset_across <= 5) & (offset_along <= 50)
    scene = dataclasses.replace(
        _synthetic_scene({}, target=None),
        depth=np.full(bar.shape, 1.0, np.float32),
        heights=np.where(bar, 0.04, 0.0),
        fx=1000.0,
        camera_height=1.0,
    )
    pad_height = 0.0
    across = 0.6 + math.pi / 2  # the closing axis across the bar
    crop = grasp_crop(scene, bar, (90.0, 90.0), across, pad_height)
    assert crop.shape == (2, GRASP_CROP, GRASP_CROP) and crop.dtype == np.float32
    # The bar runs down the crop's middle columns; 10 mm at 4 mm per px is 2-3 columns; heights relative to the pads.
    middle = crop[:, GRASP_CROP // 2]
    occupied = np.flatnonzero(middle[1] > 0.5)
    assert 2 <= len(occupied) <= 3 and abs(occupied.mean() - (GRASP_CROP - 1) / 2) <= 1
    assert middle[0, occupied].max() == pytest.approx(0.4, abs=0.05) and middle[0, 0] == pytest.approx(0.0)
    length = np.count_nonzero(crop[1, :, occupied[0]] > 0.5)  # the bar's 100 mm at 4 mm per px, of the 128 mm
    assert 24 <= length <= 26
    # Along the bar instead, it fills the crop's middle rows; the grasp turned by 180 degrees is the crop flipped.
    assert np.array_equal(grasp_crop(scene, bar, (90.0, 90.0), 0.6, pad_height)[1].T > 0.5, crop[1] > 0.5)
    turned = grasp_crop(scene, bar, (90.0, 90.0), across + math.pi, pad_height)
    assert np.allclose(turned, crop[:, ::-1, ::-1], atol=1e-4)


@pytest.mark.parametrize("setup", ["1", "2", "3", "4", "5"])
def test_a_setup_without_a_shipped_checkpoint_names_the_setting_to_give(
    setup: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every learned component of the registry a setup uses: with no shipped file and none given, one line naming
    the key and the command that writes one; the components without a checkpoint still build."""
    from mssearch.cli import experiment_for
    from mssearch.config import ConfigError
    from mssearch.policies import setups
    from mssearch.policies.learned import checkpoints

    monkeypatch.setattr(checkpoints, "SHIPPED", tmp_path)  # an installation that ships no checkpoint
    spec = experiment_for(["command=eval", f"setup='{setup}'"]).setup
    learned = [setups.entry(part) for part in spec.components if setups.entry(part).shipped is not None]
    assert setups.checkpoint_paths(spec) == {}
    if not learned:
        assert setups.check_checkpoints(spec) == {}
        return
    with pytest.raises(ConfigError) as error:
        setups.check_checkpoints(spec)
    first = learned[0]
    message = str(error.value)
    assert f"{first.checkpoint_key}=PATH" in message and first.trainer in message and "\n" not in message
    assert all(hasattr(setups.SECTION_SCHEMAS[part.sections[0]](), "checkpoint") for part in learned)


def test_the_registry_names_what_each_setup_composes() -> None:
    from mssearch.cli import experiment_for
    from mssearch.policies.hierarchy import PairSelectionPolicy
    from mssearch.policies.setups import episode_settings, make_policy

    expected = {
        "1": ("learned", "fsp", "heuristic"),
        "2": ("learned", "learned", "heuristic"),
        "3": ("learned", "fsp", "learned"),
        "4": ("learned", "learned", "learned"),
        "5": ("learned", "learned", "selection"),
    }
    for setup, (grasp, push, asp) in expected.items():
        settings = episode_settings(experiment_for([f"setup='{setup}'"]).setup)
        assert (settings["setup.grasp"], settings["setup.push"], settings["setup.asp"]) == (grasp, push, asp)
        assert ("asp.grasp_threshold" in settings) == (asp == "heuristic")
        assert ("selection.grasp_threshold" in settings) == (asp == "selection")
        assert ("learned_grasp.samples" in settings) == (grasp == "learned")
    policy = make_policy(experiment_for(["setup='5'"]).setup)
    assert isinstance(policy, PairSelectionPolicy)

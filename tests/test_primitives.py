"""Pushes and grasps in physics: friction grasps that lift and deliver, pushes that move objects."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mssearch.cli import experiment_for
from mssearch.eval.graspable import drop_alone
from mssearch.perception.scene import observe
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.sim import primitives
from mssearch.sim.cell import DropRegion, WorkCell
from mssearch.sim.factory import make_world
from mssearch.sim.objects import builtin_kinds
from mssearch.sim.oracle import ground_truth_grasp
from mssearch.sim.world import World
from mssearch.spec import WorldSpec

KINDS = {kind.name: kind for kind in builtin_kinds()}


def _yaw(angle: float) -> list[float]:
    return [0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]


def test_ground_truth_grasps_lift_and_deliver_every_kind_that_fits(world: World) -> None:
    """Each kind alone in the bin; even-numbered kinds are the target (-> drop region), the others go to the
    secondary bin while a golf ball in a corner is the target."""
    rng = np.random.default_rng(3)
    fitting = delivered = 0
    for index, kind in enumerate(KINDS.values()):
        placements = [(kind, [0.5, 0.0, 0.12], _yaw(rng.uniform(-math.pi, math.pi)))]
        is_target = index % 2 == 0
        if not is_target:
            placements.append((KINDS["golf_ball"], [0.35, 0.2, 0.05], _yaw(0.0)))
        world.arrange(placements, target=0 if is_target else 1)
        body = next(b for b, name in world.objects.items() if name == kind.name and (is_target or b != world.target))
        plan = ground_truth_grasp(world, body, kind)
        if plan is None:
            continue
        fitting += 1
        outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
        assert outcome.executed and outcome.primitive == "grasp"
        if outcome.lifted:
            assert outcome.grasped == body
            assert outcome.destination == ("drop_region" if is_target else "secondary_bin")
            # Judged once at rest: a second more of physics moves nothing out of where it was judged.
            assert outcome.at_rest
            for _ in range(240):
                world.step()
            stays = world.in_drop_region(body) if is_target else world.in_secondary_bin(body)
            assert stays == outcome.delivered
        delivered += outcome.delivered
        assert outcome.sim_steps > 0 and outcome.wall_s > 0
    assert fitting >= 15
    assert delivered / fitting >= 0.9


def test_grasp_holds_by_friction_only() -> None:
    """Everything in physics (sim=all_physics: no kinematic carry): the pads' friction lifts and carries the box to
    the drop region, with no constraint; with frictionless pads the same grasp lifts nothing."""
    world = make_world(experiment_for(["command=render", "sim=all_physics"]).world)
    try:
        for friction, holds in ((1.0, True), (0.0, False)):
            world.arrange([(KINDS["sugar_box"], [0.5, 0.0, 0.12], _yaw(0.3))])
            p = world.physics.p
            for finger in (9, 10):
                p.changeDynamics(world.panda.body, finger, lateralFriction=friction)
            plan = ground_truth_grasp(world, world.target, KINDS["sugar_box"])
            assert plan is not None
            outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
            assert outcome.lifted == holds and outcome.delivered == holds and world.target_in_drop_region() == holds
            assert p.getNumConstraints() == 0
    finally:
        world.close()


def test_a_flat_sponge_is_lifted_and_the_action_solver_iterations_restored(world: World, cfg) -> None:
    """The 6 g sponge lying flat, planned from the depth image and grasped: with the actions' 20 solver iterations
    the 20 N squeeze spun it out of the pads in every one of these drops (docs/history.md); the grasp's squeeze,
    lift and carry run at ``sim.grasp_solver_iterations``, and the actions' setting is back afterwards."""
    planner = AntipodalGraspPlanner(cfg.setup.section("grasp"))
    p = world.physics.p
    for index in (0, 1, 3):  # drops that come to rest flat (scripts/graspable.py's drops)
        drop_alone(world, KINDS["sponge"], index)
        _, orientation = world.pose(world.target)
        assert abs(np.array(p.getMatrixFromQuaternion(orientation))[8]) > 0.99  # lying flat
        plan = planner.plan(observe(world, world.render(), 0), world.target)
        assert plan is not None
        outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
        assert outcome.lifted and outcome.delivered, index
        solver = p.getPhysicsEngineParameters()["numSolverIterations"]
        assert solver == world.config.action_solver_iterations != world.config.grasp_solver_iterations


def test_grasp_of_empty_space_lifts_nothing(world: World) -> None:
    world.arrange([(KINDS["sugar_box"], [0.6, 0.15, 0.12], _yaw(0.0))])
    outcome = primitives.grasp(world, [0.42, -0.1, world.bin.floor_top + 0.03], 0.0, 0.07, 0.015)
    assert outcome.executed and not outcome.lifted and outcome.reason == "not_lifted" and outcome.grasped is None
    assert world.in_bin(world.target)


@pytest.mark.parametrize("direction", [0.0, math.pi / 2, -2.4])
def test_push_moves_an_isolated_object_along_its_direction(world: World, direction: float) -> None:
    world.arrange([(KINDS["tomato_soup_can"], [0.5, 0.0, 0.1], _yaw(0.0))])
    before, _ = world.pose(world.target)
    heading = np.array([math.cos(direction), math.sin(direction), 0.0])
    start = before - 0.07 * heading
    start[2] = world.bin.floor_top + 0.03
    outcome = primitives.push(world, start, direction, direction + math.pi / 2)
    assert outcome.executed and outcome.reason == "ok" and not outcome.bin_collision
    world.settle(1.0)
    after, _ = world.pose(world.target)
    assert float((after - before) @ heading) >= 0.03


def test_push_into_a_wall_is_refused_by_the_precheck(world: World) -> None:
    world.arrange([(KINDS["tomato_soup_can"], [0.5, 0.0, 0.1], _yaw(0.0))])
    wall_x = world.bin.inner.high[0]
    start = [wall_x - 0.03, 0.0, world.bin.floor_top + 0.03]
    outcome = primitives.push(world, start, 0.0, math.pi / 2)
    assert not outcome.executed and outcome.reason == "bin_collision" and outcome.bin_collision
    assert outcome.sim_steps == 0


def test_the_grasp_reach_check_answers_what_the_primitive_would_and_moves_nothing(world: World) -> None:
    """``grasp_reach`` (what a grasp policy may ask through ``SceneObservation.reach``) gives the reason the grasp
    primitive refuses a grasp before it moves, and ``ok`` for one it executes; the world's joints are left alone."""
    world.arrange([(KINDS["tomato_soup_can"], [0.5, 0.0, 0.1], _yaw(0.0))])
    p, body = world.physics.p, world.panda.body
    joints = [p.getJointState(body, joint)[:2] for joint in range(p.getNumJoints(body))]
    low = world.bin.floor_top + 0.03
    wall_x = world.bin.inner.high[0]
    cases = {
        "ok": ([0.5, 0.0, low], 0.0, (0.0, 0.0)),
        "bin_collision": ([wall_x - 0.02, 0.0, low], 0.0, (0.0, 0.0)),  # a finger in the wall
        "unreachable": ([0.5, 0.0, low], 0.0, (math.radians(80), 0.0)),
    }
    for expected, (centre, axis, tilt) in cases.items():
        assert primitives.grasp_reach(world, centre, axis, 0.07, 0.015, tilt) == expected
        assert [p.getJointState(body, joint)[:2] for joint in range(p.getNumJoints(body))] == joints
    for expected in ("bin_collision", "unreachable"):
        centre, axis, tilt = cases[expected]
        outcome = primitives.grasp(world, centre, axis, 0.07, 0.015, tilt)
        assert (outcome.executed, outcome.reason, outcome.sim_steps) == (False, expected, 0)
    centre, axis, tilt = cases["ok"]
    assert primitives.grasp(world, centre, axis, 0.07, 0.015, tilt).executed


def test_the_reach_check_on_the_robots_model_agrees_with_the_primitives_check_in_the_world(world: World) -> None:
    """Over grasps spread across the bin and its walls, top-down and tilted, the model's answer (the IK twin and its
    bins) is the one the primitive's own check gives in the world, with the hand opened as the primitive opens it."""
    from mssearch.sim.gripper import FINGER_OPEN
    from mssearch.sim.panda import hand_yaw_for_axis

    world.arrange([(KINDS["tomato_soup_can"], [0.5, 0.0, 0.1], _yaw(0.0))])
    rng = np.random.default_rng(0)
    low, high = world.bin.inner.low - 0.03, world.bin.inner.high + 0.03
    answers = []
    for _ in range(60):
        centre = [*rng.uniform(low, high), world.bin.floor_top + rng.uniform(0.01, 0.12)]
        axis, width, depth = rng.uniform(-math.pi, math.pi), rng.uniform(0.02, 0.078), rng.uniform(0.006, 0.03)
        tilt = (0.0, 0.0) if rng.random() < 0.5 else tuple(rng.uniform(-0.7, 0.7, 2))
        model = primitives.grasp_reach(world, centre, axis, width, depth, tilt)
        path = primitives._grasp_path(world.config, centre, axis, width, depth, tilt)
        motion = primitives.Motion(world)
        motion.tilt = path.rotation
        world.panda.set_fingers(path.each)
        in_world = primitives._choose_heading(motion, hand_yaw_for_axis(axis), path.waypoints)[1]
        world.panda.set_fingers(FINGER_OPEN)
        assert model == in_world, (centre, axis, width, depth, tilt)
        answers.append(model)
    assert {"ok", "bin_collision", "unreachable"} <= set(answers)


def test_primitive_loops_are_bounded(world: World) -> None:
    """A push that starts inside an object still ends within its step budget."""
    world.arrange([(KINDS["cracker_box"], [0.5, 0.0, 0.12], _yaw(0.0))])
    position, _ = world.pose(world.target)
    outcome = primitives.push(world, [position[0], position[1], world.bin.floor_top + 0.03], 0.0, math.pi / 2)
    assert outcome.sim_steps < 3000


def test_a_lift_until_decided_ends_early_only_when_nothing_can_come_up(world: World, cfg) -> None:
    """``lift(until_decided=True)``, what the grasp labels run: the same lifted object as the full lift, and a grasp
    that closes on nothing ends right after the squeeze, in fewer simulation steps than the full lift."""
    planner = AntipodalGraspPlanner(cfg.setup.section("grasp"))
    drop_alone(world, KINDS["sponge"], 0)
    state = world.save_state()
    plan = planner.plan(observe(world, world.render(), 0), world.target)
    assert plan is not None
    outcomes = {}
    for early in (False, True):
        world.restore_state(state)
        outcomes[early] = primitives.lift(world, plan.centre, plan.axis_angle, plan.width, plan.depth, early)
    assert outcomes[True].lifted and outcomes[False].lifted
    assert outcomes[True].grasped == outcomes[False].grasped == world.target
    assert outcomes[True].sim_steps == outcomes[False].sim_steps  # held to the top: nothing cut
    empty = {}
    for early in (False, True):
        world.restore_state(state)
        away = world.bin.inner.centre + np.array([-0.08, -0.1])  # the sponge lies within 5 cm of the centre
        empty[early] = primitives.lift(world, [*away, world.bin.floor_top + 0.03], 0.0, 0.07, 0.015, early)
    assert empty[True].executed and not empty[True].lifted and empty[True].grasped is None
    assert not empty[False].lifted and empty[True].sim_steps < empty[False].sim_steps


def _early_and_fixed() -> dict[bool, World]:
    return {
        early: make_world(experiment_for(["command=render", f"sim.early_end={early}"]).world) for early in (True, False)
    }


def _poses(world: World) -> np.ndarray:
    return np.array([world.pose(body)[0] for body in world.objects])


def test_an_early_ending_push_retreat_and_failed_lift_end_where_the_fixed_ones_did() -> None:
    """``sim.early_end``: a push's retreat and a lift that caught nothing stop once no object touches the robot, and
    the heap settles instead of the fixed tail. On the same heap, the same push leaves every object where the fixed
    push left it (within 5 mm), with the same outcome, in fewer simulation steps. The empty grasp above the heap
    touches nothing in either version; over it the heap's slow creep runs at other solver iterations (the fixed lift's
    100 against the settle's 20), which moved a leaning mustard bottle 11 mm and a pear 6 mm: the bound after it is
    1 mm for the median object and 2 cm for any."""
    worlds = _early_and_fixed()
    try:
        for seed in (10_000, 10_003):
            outcomes, pushed, poses = {}, {}, {}
            for early, world in worlds.items():
                world.new_trial(seed, 20)
                body = max(world.objects_in_bin(), key=lambda b: world.aabb(b)[1][2])  # the top object
                position, _ = world.pose(body)
                start = np.array([*(position[:2] - [0.07, 0.0]), world.aabb(body)[1][2] - 0.02])
                push = primitives.push(world, start, 0.0, math.pi / 2)
                pushed[early] = _poses(world)
                # An empty grasp well above the heap's top object: the fingers close on nothing.
                empty = primitives.grasp(world, [*world.bin.inner.centre, 0.30], 0.0, 0.07, 0.0)
                outcomes[early], poses[early] = (push, empty), _poses(world)
            (push_early, empty_early), (push_fixed, empty_fixed) = outcomes[True], outcomes[False]
            assert push_early.executed and push_fixed.executed
            assert push_early.sim_steps < push_fixed.sim_steps
            assert not empty_early.lifted and not empty_fixed.lifted and empty_early.reason == empty_fixed.reason
            assert empty_early.sim_steps < empty_fixed.sim_steps
            apart = np.linalg.norm(pushed[True] - pushed[False], axis=1)
            assert np.median(apart) < 0.001 and np.max(apart) < 0.005, seed
            apart = np.linalg.norm(poses[True] - poses[False], axis=1)
            assert np.median(apart) < 0.001 and np.max(apart) < 0.02, seed
    finally:
        for world in worlds.values():
            world.close()


def test_the_secondary_bin_keeps_five_discarded_occluders(world: World) -> None:
    """Five of a heap's largest graspable occluders discarded one after another: each is released over the
    secondary bin's lowest free spot, and all five are still in it at the end (dropped onto the bin's centre, three
    of these five ended beside it)."""
    names = ["cracker_box", "bleach_cleanser", "mustard_bottle", "sugar_box", "potted_meat_can"]
    spots = [[0.40, -0.15], [0.40, 0.0], [0.40, 0.15], [0.60, -0.15], [0.60, 0.0]]
    placements = [(KINDS["golf_ball"], [0.5, 0.2, 0.05], _yaw(0.0))]
    placements += [(KINDS[name], [*xy, 0.14], _yaw(0.3 * index)) for index, (name, xy) in enumerate(zip(names, spots))]
    world.arrange(placements, target=0)
    occluders = [body for body in world.objects if body != world.target]
    released = []
    for body in occluders:
        plan = ground_truth_grasp(world, body, KINDS[world.objects[body]])
        assert plan is not None
        outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
        assert outcome.lifted and outcome.destination == "secondary_bin" and outcome.delivered, world.objects[body]
        released.append(world.pose(body)[0][:2])
    for _ in range(240):
        world.step()
    assert all(world.in_secondary_bin(body) for body in occluders)
    # Not onto one pile: the later ones went where the bin was still empty.
    assert min(np.linalg.norm(a - b) for i, a in enumerate(released) for b in released[i + 1 :]) > 0.03


def test_release_spots_avoid_what_lies_in_the_destination(world: World) -> None:
    """The lowest spot of an empty area is its centre; with a box lying at the centre, the lowest spots are
    beside it, clear of its footprint."""
    world.arrange([(KINDS["sugar_box"], [0.5, 0.0, 0.12], _yaw(0.0))])
    area = world.secondary_bin.inner
    spot, height = primitives.release_spots(world, world.target, area)[0]
    assert height == 0.0 and np.allclose(spot, area.centre)
    lying = world.arrange(
        [(KINDS["golf_ball"], [0.5, 0.0, 0.05], _yaw(0.0)), (KINDS["cracker_box"], [*area.centre, 0.06], _yaw(0.0))]
    )
    box = next(body for body in world.objects if world.objects[body] == "cracker_box")
    assert lying.outside_bin == ["cracker_box"] and world.in_secondary_bin(box)
    spot, height = primitives.release_spots(world, world.target, area)[0]
    box_low, box_high = world.aabb(box)
    ball_low, ball_high = world.aabb(world.target)
    half = (ball_high - ball_low)[:2] / 2
    assert height == 0.0 and not (np.all(box_low[:2] < spot + half) and np.all(box_high[:2] > spot - half))


@pytest.mark.parametrize("kind", ["tennis_ball", "racquetball", "tomato_soup_can"])
def test_a_released_ball_or_can_stays_in_the_drop_tray(kind: str) -> None:
    """A round target grasped and released over the drop region is judged at rest inside it; and the tray's rim is
    what holds one that rolls: rolled at 0.8 m/s towards the rim it stays in, without a rim it leaves the region."""
    worlds = {
        rim: make_world(WorldSpec(cell=replace(WorkCell(), drop_region=DropRegion(rim_height=rim))))
        for rim in (0.03, 0.0)
    }
    try:
        world = worlds[0.03]
        lying = _yaw(0.0) if kind != "tomato_soup_can" else [math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)]
        world.arrange([(KINDS[kind], [0.5, 0.0, 0.08], lying)])
        plan = ground_truth_grasp(world, world.target, KINDS[kind])
        assert plan is not None
        outcome = primitives.grasp(world, plan.centre, plan.axis_angle, plan.width, plan.depth)
        assert outcome.lifted and outcome.delivered and outcome.at_rest and world.target_in_drop_region()
        for rim, rolled in worlds.items():
            region = rolled.config.drop_region
            rolled.arrange([(KINDS[kind], [*region.center, 0.05], lying)])
            rolled.physics.p.resetBaseVelocity(rolled.target, [0.8, 0.0, 0.0], [0.0, -0.8 / 0.03, 0.0])  # rolling on
            rolled.settle(3.0)
            assert rolled.target_in_drop_region() == (rim > 0), (kind, rim)
    finally:
        for world in worlds.values():
            world.close()

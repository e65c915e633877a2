"""Pushes and grasps in physics: friction grasps that lift and deliver, pushes that move objects."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mssearch.cli import compose_config
from mssearch.eval.graspable import drop_alone
from mssearch.perception.scene import observe
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.sim import primitives
from mssearch.sim.factory import make_world
from mssearch.sim.objects import builtin_kinds
from mssearch.sim.oracle import ground_truth_grasp
from mssearch.sim.world import World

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
    world = make_world(compose_config(["command=render", "sim=all_physics"]))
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
    planner = AntipodalGraspPlanner(cfg.grasp)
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


def test_primitive_loops_are_bounded(world: World) -> None:
    """A push that starts inside an object still ends within its step budget."""
    world.arrange([(KINDS["cracker_box"], [0.5, 0.0, 0.12], _yaw(0.0))])
    position, _ = world.pose(world.target)
    outcome = primitives.push(world, [position[0], position[1], world.bin.floor_top + 0.03], 0.0, math.pi / 2)
    assert outcome.sim_steps < 3000


def test_a_lift_until_decided_ends_early_only_when_nothing_can_come_up(world: World, cfg) -> None:
    """``lift(until_decided=True)``, what the grasp labels run: the same lifted object as the full lift, and a grasp
    that closes on nothing ends right after the squeeze, in fewer simulation steps than the full lift."""
    planner = AntipodalGraspPlanner(cfg.grasp)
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

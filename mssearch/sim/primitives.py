"""Motion primitives in physics: a linear push and a top-down parallel-jaw grasp (paper §IV-A, §V-A).

The Panda runs under position control; pushes and grasps act on the objects only through simulated contacts.
A grasp holds its object by friction alone: no constraint attaches it, and no object in the bin is moved by
hand. Two shortcuts, in free space only, are switched by config (``sim.kinematic_transit``,
``sim.kinematic_carry``): free-space transit of the arm, checked to touch nothing, is done by setting joint
states; and after a lift has proved a grasp, arm and object are carried over the destination kinematically. There
a target is lowered in physics until it is just above the table, the fingers open, and the primitive returns once
the object has come to rest (bounded), so that a delivery is judged where the object stays. Every motion loop is
bounded in simulation steps.

Units: metres, radians, seconds; world frame, z up.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from mssearch.config import SimConfig
from mssearch.sim.cell import WorkCell
from mssearch.sim.gripper import FINGER_OPEN, PAD_GAP_OPEN
from mssearch.sim.panda import (
    FINGER_JOINTS,
    HOME_JOINTS,
    hand_yaw_for_axis,
    quaternion_product,
    rotate_vector,
    tilt_rotation,
    top_down,
    wrap_angle,
)
from mssearch.sim.world import Box2D, World

PUSH_DISTANCE = 0.10
# IK solutions farther than this from the requested tool position count as unreachable (m).
REACH_TOLERANCE = 0.005
# A contact with a bin pressing harder than this (N) during a motion counts as a bin collision.
BIN_FORCE = 5.0
RETREAT_HEIGHT = 0.06
# The kinematic part of a descent goes down in 1 cm steps, then in 2 mm steps from the last free height (m).
SCAN_STEPS = (0.01, 0.002)
# A finger opening after a grasp is bounded by this many steps (at 0.2 m/s the full 4 cm take 48).
OPEN_STEPS = 48
# The carry brings a held object's lowest point this high over its destination's floor and contents (m).
CARRY_GAP = 0.10
# Release spots over a destination: a lattice of this many points a side (primitives.release_spots).
RELEASE_GRID = 5


@dataclass
class Outcome:
    """What a primitive did. ``reason`` is ``ok`` when executed as planned, else why not (or what went wrong):
    ``unreachable``, ``bin_collision`` (the kinematic pre-check found the path hits a bin), ``blocked`` (the
    transit pose is not free), ``not_lifted`` (a grasp that closed on nothing it could lift). ``at_rest``: a
    released object came to rest within ``sim.release_max_seconds``."""

    primitive: str
    executed: bool
    reason: str
    bin_collision: bool = False
    grasped: int | None = None
    lifted: bool = False
    destination: str | None = None
    delivered: bool = False
    at_rest: bool = False
    sim_steps: int = 0
    wall_s: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


class Motion:
    """Arm motions on a :class:`World`: kinematic jumps, Cartesian lines in physics, contact scans."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.panda = world.panda
        self.config = world.config
        self.p = world.physics.p
        self.steps = 0
        self.bin_contact = False
        # Steps the lift left out by ending early (0: it ran whole).
        self.left_out = 0
        # A world-frame rotation applied to every top-down hand pose of this motion (a tilted grasp), or None.
        self.tilt: tuple[float, float, float, float] | None = None

    def orientation(self, yaw: float) -> tuple[float, float, float, float]:
        """The hand's orientation at heading ``yaw``: top-down, tilted by :attr:`tilt` when set."""
        return top_down(yaw) if self.tilt is None else quaternion_product(self.tilt, top_down(yaw))

    # ----------------------------------------------------------------- kinematics and checks
    def solve(self, position: Sequence[float], yaw: float, seed: Sequence[float] | None = None) -> np.ndarray | None:
        """Joints for a tool pose (top-down at heading ``yaw``, or tilted: :meth:`orientation`), or None when the
        pose is out of reach."""
        joints, error = self.panda.inverse_kinematics(
            position, self.orientation(yaw), self.panda.joints() if seed is None else seed
        )
        return joints if error < REACH_TOLERANCE else None

    def touching(self, bodies: Sequence[int], margin: float = 0.0) -> bool:
        """Whether the robot is within ``margin`` (m) of any of ``bodies`` in its current joint state."""
        return any(self.p.getClosestPoints(self.panda.body, body, margin) for body in bodies)

    def free(self) -> bool:
        """No object touches the robot (the contacts of the last step): whatever the arm does next in free space
        cannot move an object."""
        return not any(self.p.getContactPoints(self.panda.body, body) for body in self.world.objects)

    def settle_heap(self, max_steps: int, check_every: int = 8) -> None:
        """Step until every object is at rest (checked every ``check_every`` steps), at most ``max_steps``: what
        replaces a contact-free tail of fixed duration, so that the next observation sees a heap at rest."""
        for index in range(max_steps):
            if index % check_every == 0 and self.world.at_rest():
                return
            self.step()

    def others(self, exclude: Sequence[int] = ()) -> list[int]:
        world = self.world
        fixed = [world.bin.body, world.secondary_bin.body, *([world.drop_tray] if world.drop_tray is not None else [])]
        return [*fixed, *[b for b in world.objects if b not in exclude]]

    def path_hits(self, waypoints: Sequence[Sequence[float]], yaw: float, bodies: Sequence[int]) -> bool | None:
        """Kinematic check of tool waypoints against ``bodies``: True if any pose touches them, None when a
        waypoint is out of reach. Restores the arm's joints afterwards."""
        saved = self.panda.joints()
        seed = saved
        try:
            for waypoint in waypoints:
                joints = self.solve(waypoint, yaw, seed)
                if joints is None:
                    return None
                seed = joints
                for joint, value in enumerate(joints):
                    self.p.resetJointState(self.panda.body, joint, float(value))
                if self.touching(bodies):
                    return True
            return False
        finally:
            for joint, value in enumerate(saved):
                self.p.resetJointState(self.panda.body, joint, float(value))

    # ----------------------------------------------------------------- motions
    def step(self) -> None:
        self.world.step()
        self.steps += 1

    def jump(self, joints: Sequence[float]) -> None:
        """Kinematic free-space transit: set the joint states (and motor targets) directly."""
        self.panda.set_joints(joints)

    def go_home(self) -> None:
        if self.config.kinematic_transit:
            self.jump(HOME_JOINTS)
        else:
            position, _ = self.panda.forward_kinematics(HOME_JOINTS)
            with self.world.in_phase("transit"):
                self.line(position, self.current_yaw(), self.config.transit_speed)
                self.settle_arm(HOME_JOINTS)

    def current_yaw(self) -> float:
        _, orientation = self.panda.tool_pose()
        rotation = np.array(self.p.getMatrixFromQuaternion(orientation.tolist())).reshape(3, 3)
        # The hand's x axis lies horizontal for a top-down pose; its heading is the hand yaw.
        return math.atan2(rotation[1, 0], rotation[0, 0])

    def settle_arm(self, joints: Sequence[float], max_steps: int = 120) -> None:
        self.panda.command_joints(joints)
        for _ in range(max_steps):
            self.step()
            if np.max(np.abs(self.panda.joints() - np.asarray(joints))) < 2e-3:
                break

    def transit(self, position: Sequence[float], yaw: float) -> bool:
        """Free-space move to a tool pose at transit height; False when out of reach or not free."""
        joints = self.solve(position, yaw, HOME_JOINTS)
        if joints is None:
            return False
        if self.config.kinematic_transit:
            saved = self.panda.joints()
            self.jump(joints)
            if self.touching(self.others(), 0.002):
                self.jump(saved)
                return False
            return True
        start, _ = self.panda.tool_pose()
        lifted = np.array([*start[:2], max(start[2], position[2])])
        with self.world.in_phase("transit"):
            self.line(lifted, yaw, self.config.transit_speed)
            self.line(position, yaw, self.config.transit_speed)
        return True

    def line(
        self,
        target: Sequence[float],
        yaw: float,
        speed: float,
        max_extra_steps: int = 60,
        stop: Callable[[], bool] | None = None,
    ) -> int:
        """Move the tool along a straight line to ``target`` at ``speed`` (m/s) in physics.

        IK every ``sim.ik_every`` control steps; joint targets are interpolated in between. Bounded: the line's
        duration in steps plus ``max_extra_steps`` to converge. ``stop`` is asked after every IK block: when it says
        True, the arm holds where it is and the line ends there. Returns how many steps the line left out by
        stopping (at most what it would still have run; 0 when it ran to its end).
        """
        start, _ = self.panda.tool_pose()
        target = np.asarray(target, dtype=float)
        distance = float(np.linalg.norm(target - start))
        steps = max(1, int(math.ceil(distance / speed / self.config.time_step)))
        every = max(1, self.config.ik_every)
        previous = self.panda.joints()
        seed = previous
        bins = (self.world.bin.body, self.world.secondary_bin.body)
        for block_start in range(0, steps, every):
            block_end = min(steps, block_start + every)
            waypoint = start + (target - start) * (block_end / steps)
            joints, _ = self.panda.inverse_kinematics(waypoint, self.orientation(yaw), seed)
            seed = joints
            for index in range(block_start, block_end):
                fraction = (index + 1 - block_start) / (block_end - block_start)
                self.panda.command_joints(previous + (joints - previous) * fraction)
                self.step()
            previous = joints
            self._watch_bins(bins)
            if stop is not None and stop():
                self.panda.command_joints(self.panda.joints())
                return steps - block_end + max_extra_steps
        for _ in range(max_extra_steps):
            position, _ = self.panda.tool_pose()
            if np.linalg.norm(position - target) < 1e-3:
                break
            self.step()
        return 0

    def _watch_bins(self, bins: Sequence[int]) -> None:
        for body in bins:
            for contact in self.p.getContactPoints(self.panda.body, body):
                if contact[9] > BIN_FORCE:
                    self.bin_contact = True

    def scan_down(
        self, xy: Sequence[float], z_from: float, z_to: float, yaw: float, exclude: Sequence[int] = ()
    ) -> float:
        """Lower the tool kinematically from ``z_from`` towards ``z_to`` while the robot stays
        ``sim.approach_clearance`` away from everything: in 1 cm steps, then from the last free height in 2 mm
        steps. Returns the lowest free height reached (the rest of the descent then runs in physics)."""
        bodies = self.others(exclude)
        z = z_from
        seed = self.panda.joints()
        for step in SCAN_STEPS:
            for _ in range(int(math.ceil((z - z_to) / step))):
                candidate = max(z_to, z - step)
                joints = self._jump_if_free([xy[0], xy[1], candidate], yaw, seed, bodies)
                if joints is None:
                    break
                seed, z = joints, candidate
        return z

    def _jump_if_free(
        self, position: Sequence[float], yaw: float, seed: np.ndarray, bodies: Sequence[int]
    ) -> np.ndarray | None:
        """One step of a kinematic scan: jump to the tool pose at ``position`` if it is reachable and keeps the robot
        ``sim.approach_clearance`` from ``bodies``; its joints, or None (the arm left where it was)."""
        joints = self.solve(position, yaw, seed)
        if joints is None:
            return None
        saved = self.panda.joints()
        self.jump(joints)
        if self.touching(bodies, self.config.approach_clearance):
            self.jump(saved)
            return None
        return joints

    def descend(self, xy: Sequence[float], z_from: float, z_to: float, yaw: float) -> None:
        """Descend from ``z_from`` to ``z_to``: the contact-free part kinematically (when transit is), the rest
        in physics."""
        if self.config.kinematic_transit:
            z_from = self.scan_down(xy, z_from, z_to, yaw)
        if z_from - z_to > 1e-4:
            self.line([xy[0], xy[1], z_to], yaw, self.config.descend_speed)

    def approach(self, start: Sequence[float], end: Sequence[float], yaw: float) -> None:
        """A tilted hand's descent from ``start`` to ``end`` along the line between them (its approach axis): the
        contact-free part kinematically when transit is (:meth:`scan_along`), the rest in physics at
        ``sim.descend_speed``. (A top-down descent, :meth:`descend`, is this motion straight down; it keeps its own
        arithmetic, on which the stored records depend bit for bit.)"""
        start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        reached = self.scan_along(start, end, yaw) if self.config.kinematic_transit else 0.0
        if float(np.linalg.norm(end - start)) - reached > 1e-4:
            self.line(end, yaw, self.config.descend_speed)

    def scan_along(self, start: np.ndarray, end: np.ndarray, yaw: float) -> float:
        """:meth:`scan_down` along the segment ``start`` -> ``end``: the tool moved kinematically in 1 cm, then 2 mm
        steps while the robot stays ``sim.approach_clearance`` from everything; returns how far it got (m)."""
        bodies = self.others()
        length = float(np.linalg.norm(end - start))
        direction = (end - start) / max(length, 1e-12)
        travelled = 0.0
        seed = self.panda.joints()
        for step in SCAN_STEPS:
            for _ in range(int(math.ceil((length - travelled) / step))):
                candidate = min(length, travelled + step)
                joints = self._jump_if_free(start + direction * candidate, yaw, seed, bodies)
                if joints is None:
                    break
                seed, travelled = joints, candidate
        return travelled

    def fingers(self, each: float, max_steps: int = 96) -> None:
        """Drive both fingers to ``each`` (m from the centre) in physics until they stop; bounded."""
        self.panda.command_fingers(each, self.config.finger_force)
        previous = self.panda.finger_opening()
        for index in range(max_steps):
            self.step()
            if index % 8 == 7:
                opening = self.panda.finger_opening()
                if abs(opening - previous) < 2e-4:
                    break
                previous = opening


def _ends_early(config: WorkCell) -> bool:
    """Whether a primitive's contact-free tail ends early (``sim.early_end``): a line that leaves the heap stops once
    no object touches the robot, and the rest of the way home is kinematic free-space transit, so only with
    ``sim.kinematic_transit``; all-physics runs keep every motion whole."""
    return bool(config.kinematic_transit and config.early_end)


def _yaw_candidates(yaw: float) -> list[float]:
    """A parallel-jaw hand is symmetric under a half turn: try both headings (joint 7 is limited to ±2.97)."""
    return [wrap_angle(yaw), wrap_angle(yaw + math.pi)]


def _choose_heading(
    motion: Motion,
    hand_yaw: float,
    waypoints: list[np.ndarray],
    path_hits: Callable[[Sequence[Sequence[float]], float, Sequence[int]], bool | None] | None = None,
) -> tuple[float | None, str]:
    """The first hand heading (``hand_yaw`` or its half turn) whose tool waypoints reach and miss both bins,
    checked kinematically (``path_hits``: :meth:`Motion.path_hits` in the world); else None and why
    (``unreachable`` or ``bin_collision``)."""
    bins = [motion.world.bin.body, motion.world.secondary_bin.body]
    path_hits = motion.path_hits if path_hits is None else path_hits
    reason = "unreachable"
    for candidate in _yaw_candidates(hand_yaw):
        hits = path_hits(waypoints, candidate, bins)
        if hits is None:
            continue
        if not hits:
            return candidate, "ok"
        reason = "bin_collision"
    return None, reason


def _refused(primitive: str, reason: str, clock: float) -> Outcome:
    """The outcome of a primitive that did not run: nothing was simulated."""
    return Outcome(
        primitive, False, reason, bin_collision=reason == "bin_collision", wall_s=time.perf_counter() - clock
    )


def push(
    world: World, start: Sequence[float], direction: float, yaw: float, distance: float = PUSH_DISTANCE
) -> Outcome:
    """Push with closed fingers from tool point ``start`` (world, m) along world angle ``direction`` (rad) for
    ``distance`` (m). ``yaw`` (rad) is the gripper yaw phi, given as the world angle of the fingers' closing
    axis (as for :func:`grasp`): ``direction + pi/2`` pushes with the hand's broad side. Not executed when every
    hand heading's path would hit a bin (kinematic pre-check) or the start is out of reach."""
    clock = time.perf_counter()
    motion = Motion(world)
    config = world.config
    start = np.asarray(start, dtype=float)
    heading = np.array([math.cos(direction), math.sin(direction), 0.0])
    end = start + heading * distance
    above = np.array([*start[:2], config.transit_height])
    path = [start + (end - start) * fraction for fraction in np.linspace(0.0, 1.0, 6)]
    descent = [np.array([*start[:2], z]) for z in np.linspace(config.transit_height, start[2], 5)]
    world.panda.set_fingers(0.0)
    chosen, reason = _choose_heading(motion, hand_yaw_for_axis(yaw), descent + path)
    if chosen is None or not motion.transit(above, chosen):
        world.panda.set_fingers(FINGER_OPEN)
        return _refused("push", reason if chosen is None else "blocked", clock)
    with world.in_phase("push.descend"):
        motion.descend(start[:2], config.transit_height, float(start[2]), chosen)
    with world.in_phase("push.line"):
        motion.line(end, chosen, config.push_speed)
    position, _ = world.panda.tool_pose()
    retreat = [*position[:2], position[2] + RETREAT_HEIGHT]
    with world.in_phase("push.retreat"):
        left_out = motion.line(retreat, chosen, config.lift_speed, stop=motion.free if _ends_early(config) else None)
    motion.go_home()
    with world.in_phase("push.settle"):
        motion.settle_heap(left_out)
    world.panda.set_fingers(FINGER_OPEN)
    return Outcome(
        "push", True, "ok", bin_collision=motion.bin_contact, sim_steps=motion.steps, wall_s=time.perf_counter() - clock
    )


def grasp(
    world: World,
    centre: Sequence[float],
    axis_angle: float,
    width: float,
    depth: float,
    tilt: tuple[float, float] = (0.0, 0.0),
) -> Outcome:
    """Parallel-jaw grasp: open to ``width`` (m, pad gap), approach over ``centre`` (a world point on the object's
    top surface, m), bring the pads' centre to ``depth`` (m) below it, close with ``sim.finger_force`` along world
    angle ``axis_angle`` (rad), lift (:func:`lift`). Top-down, or tilted by ``tilt`` = (about, across) rad about
    and across the closing axis (``panda.tilt_rotation``), the approach then along the tilted hand's axis. A lifted
    object is carried to the drop region if it is the world's target, into the secondary bin otherwise, and
    released there."""
    clock = time.perf_counter()
    outcome, motion, chosen = _squeeze_and_lift(world, centre, axis_angle, width, depth, tilt=tilt)
    if motion is None:
        outcome.wall_s = time.perf_counter() - clock
        return outcome
    config = world.config
    left_out = 0
    try:
        if outcome.lifted:
            held = outcome.grasped
            assert held is not None
            outcome.destination = "drop_region" if held == world.target else "secondary_bin"
            outcome.at_rest = _carry(world, motion, held, outcome.destination, chosen)
            outcome.delivered = bool(
                world.in_drop_region(held) if outcome.destination == "drop_region" else world.in_secondary_bin(held)
            )
        elif motion.left_out:
            # The lift ended early, the hand touching nothing: opening the fingers and going home touch nothing
            # either (free-space transit); the heap settles instead, for at most what the fixed tail took.
            left_out = motion.left_out + OPEN_STEPS
        else:
            world.physics.set_solver_iterations(config.action_solver_iterations)
            with world.in_phase("grasp.open"):
                motion.fingers(FINGER_OPEN, max_steps=OPEN_STEPS)
    finally:
        world.physics.set_solver_iterations(config.action_solver_iterations)
    motion.go_home()
    world.panda.set_fingers(FINGER_OPEN)
    with world.in_phase("grasp.settle"):
        motion.settle_heap(left_out)
    outcome.sim_steps = motion.steps
    outcome.wall_s = time.perf_counter() - clock
    return outcome


def lift(
    world: World,
    centre: Sequence[float],
    axis_angle: float,
    width: float,
    depth: float,
    until_decided: bool = False,
    tilt: tuple[float, float] = (0.0, 0.0),
) -> Outcome:
    """The first half of :func:`grasp`, the same motions in the same physics: approach, descend, squeeze, lift by
    ``sim.lift_height``; the hand stays up holding whatever it lifted (``grasped``, ``lifted``). What a grasp
    label needs: the world is restored afterwards (``World.restore_state``), so nothing is carried or released.

    ``until_decided``: end the lift as soon as no object touches a finger (nothing was caught, or it slipped out
    and fell away), since nothing can be lifted after that: the full lift's outcome, for less when it fails. (A
    label differs from the full lift's about as often as one trial differs from the same trial run after others:
    a restored state is not bit-identical to the saved one once contacts were made in between.)"""
    clock = time.perf_counter()
    outcome, motion, _ = _squeeze_and_lift(world, centre, axis_angle, width, depth, until_decided, tilt)
    world.physics.set_solver_iterations(world.config.action_solver_iterations)
    if motion is not None:
        outcome.sim_steps = motion.steps
    outcome.wall_s = time.perf_counter() - clock
    return outcome


@dataclass
class _GraspPath:
    """The tool waypoints of a grasp's approach and lift, as :func:`_squeeze_and_lift` moves along them."""

    grasp_point: np.ndarray  # the pads' centre at the bottom of the descent
    above: np.ndarray  # the start of the descent, at transit height
    lift_point: np.ndarray
    each: float  # each finger's opening (m from the centre)
    rotation: tuple[float, float, float, float] | None  # the tilted hand's rotation; None: top-down
    waypoints: list[np.ndarray]  # the descent and the lift, what the heading check covers


def _grasp_path(
    config: SimConfig,
    centre: Sequence[float],
    axis_angle: float,
    width: float,
    depth: float,
    tilt: tuple[float, float],
) -> _GraspPath:
    centre = np.asarray(centre, dtype=float)
    grasp_point = centre - np.array([0.0, 0.0, depth])
    above = np.array([*centre[:2], config.transit_height])
    each = min(FINGER_OPEN, (min(width, PAD_GAP_OPEN) + (0.08 - PAD_GAP_OPEN)) / 2.0)
    rotation = None
    if any(angle != 0.0 for angle in tilt):
        rotation = tilt_rotation(axis_angle, *tilt)
        down = rotate_vector(rotation, (0.0, 0.0, -1.0))  # the tilted hand's approach direction
        above = grasp_point - down * ((config.transit_height - grasp_point[2]) / -down[2])
        descent = [above + (grasp_point - above) * t for t in np.linspace(0.0, 1.0, 6)]
    else:
        descent = [np.array([*centre[:2], z]) for z in np.linspace(config.transit_height, grasp_point[2], 6)]
    lift_point = grasp_point + np.array([0.0, 0.0, config.lift_height])
    return _GraspPath(grasp_point, above, lift_point, each, rotation, [*descent, lift_point])


def grasp_reach(
    world: World,
    centre: Sequence[float],
    axis_angle: float,
    width: float,
    depth: float,
    tilt: tuple[float, float] = (0.0, 0.0),
) -> str:
    """The grasp primitive's kinematic pre-check alone: ``ok`` when :func:`grasp` with these arguments would start
    moving, else the reason it would refuse (``unreachable``, ``bin_collision``). Asked of the robot's own model,
    the IK twin with the two bins built in it and no object (``World.twin_bins``), with the arm's current joints as
    the IK seed: the same waypoints, solutions and contact queries as the primitive's check in the world, and
    nothing in the world is touched (a joint reset there, even one undone at once, reorders the broadphase and
    with it later contacts). A grasp policy asks it through ``SceneObservation.reach``."""
    path = _grasp_path(world.config, centre, axis_angle, width, depth, tilt)
    motion = Motion(world)
    motion.tilt = path.rotation
    panda = world.panda
    twin, body = panda.twin.p, panda.twin_body
    saved = [twin.getJointState(body, joint)[:2] for joint in range(twin.getNumJoints(body))]

    def hits(waypoints: Sequence[Sequence[float]], yaw: float, _: Sequence[int]) -> bool | None:
        seed = panda.joints()
        for waypoint in waypoints:
            joints = motion.solve(waypoint, yaw, seed)  # on the twin, its fingers as they were
            if joints is None:
                return None
            seed = joints
            for joint, value in enumerate(joints):
                twin.resetJointState(body, joint, float(value))
            for joint in FINGER_JOINTS:  # the hand opened as the primitive opens it, for the contact query only
                twin.resetJointState(body, joint, path.each, 0.0)
            touching = any(twin.getClosestPoints(body, other, 0.0) for other in world.twin_bins)
            for joint in FINGER_JOINTS:
                twin.resetJointState(body, joint, *saved[joint])
            if touching:
                return True
        return False

    try:
        return _choose_heading(motion, hand_yaw_for_axis(axis_angle), path.waypoints, hits)[1]
    finally:  # the twin as it was: IK starts from its finger joints too
        for joint, (position, velocity) in enumerate(saved):
            twin.resetJointState(body, joint, position, velocity)


def _squeeze_and_lift(
    world: World,
    centre: Sequence[float],
    axis_angle: float,
    width: float,
    depth: float,
    until_decided: bool = False,
    tilt: tuple[float, float] = (0.0, 0.0),
) -> tuple[Outcome, Motion | None, float]:
    """Approach, descend, squeeze and lift; returns the outcome so far, the motion (None when refused before any
    contact) and the hand's yaw. Leaves the solver at ``sim.grasp_solver_iterations`` when it moved. A tilted hand
    (``tilt`` not zero) starts on its approach axis at transit height and descends along it (``Motion.approach``);
    the heading check covers that line, so an approach the Panda cannot reach is refused (``unreachable``) before
    anything moves."""
    clock = time.perf_counter()
    motion = Motion(world)
    config = world.config
    path = _grasp_path(config, centre, axis_angle, width, depth, tilt)
    grasp_point, above, lift_point = path.grasp_point, path.above, path.lift_point
    motion.tilt = path.rotation
    world.panda.set_fingers(path.each)
    chosen, reason = _choose_heading(motion, hand_yaw_for_axis(axis_angle), path.waypoints)
    if chosen is None or not motion.transit(above, chosen):
        world.panda.set_fingers(FINGER_OPEN)
        return _refused("grasp", reason if chosen is None else "blocked", clock), None, 0.0
    heights = {body: world.pose(body)[0][2] for body in world.objects}
    stop: Callable[[], bool] | None
    with world.in_phase("grasp.descend"):
        if path.rotation is not None:
            motion.approach(above, grasp_point, chosen)
        else:
            motion.descend(grasp_point[:2], config.transit_height, float(grasp_point[2]), chosen)
    # The squeeze, lift and carry with more solver iterations (sim.grasp_solver_iterations): at the actions' 20, a
    # light object squeezed at 20 N per finger spins out between the pads.
    world.physics.set_solver_iterations(config.grasp_solver_iterations)
    with world.in_phase("grasp.squeeze"):
        motion.fingers(0.0)
    if until_decided:  # a label: decided once no object touches a finger
        stop = lambda: not _fingers_touch(world)  # noqa: E731
    else:  # a grasp: nothing can be lifted once no object touches the robot, and the rest is free space
        stop = motion.free if _ends_early(config) else None
    if not (until_decided and not _fingers_touch(world)):
        with world.in_phase("grasp.lift"):
            motion.left_out = motion.line(lift_point, chosen, config.lift_speed, stop=stop)
    held = _held_object(world)
    lifted = bool(held is not None and world.pose(held)[0][2] - heights[held] > 0.5 * config.lift_height)
    outcome = Outcome("grasp", True, "ok" if lifted else "not_lifted", bin_collision=motion.bin_contact)
    outcome.grasped, outcome.lifted = held, lifted
    return outcome, motion, chosen


def _fingers_touch(world: World) -> bool:
    """Whether any object touches either finger: once none does, nothing can be lifted any more."""
    p = world.physics.p
    return any(p.getContactPoints(world.panda.body, body, link) for body in world.objects for link in (9, 10))


def _held_object(world: World) -> int | None:
    """The object touching both fingers, if any."""
    p = world.physics.p
    for body in world.objects:
        left = p.getContactPoints(world.panda.body, body, 9)
        right = p.getContactPoints(world.panda.body, body, 10)
        if left and right:
            return body
    return None


def release_spots(world: World, body: int, area: Box2D, grid: int = RELEASE_GRID) -> list[tuple[np.ndarray, float]]:
    """Where over ``area`` the held ``body`` may be released, lowest first: the centres of a ``grid`` x ``grid``
    lattice that keep its footprint (its bounding box in the world's x, y) inside the area, each with the height of
    what lies under the footprint there (the tops of the bounding boxes of the objects already in the area; the
    floor, 0, where none). Ties go to the spot nearest the area's centre, so an empty area is filled from its
    centre. A destination filled this way holds what an episode puts there: each object goes where the pile is
    lowest, not onto the last one."""
    low, high = world.aabb(body)
    half = (high - low)[:2] / 2.0
    inside = [world.aabb(other) for other in world.objects if other != body and area.contains(world.pose(other)[0])]
    first, last = area.low + half, area.high - half
    axes = [np.linspace(a, b, grid) if b > a else np.array([(a + b) / 2.0]) for a, b in zip(first, last)]
    spots = []
    for x in axes[0]:
        for y in axes[1]:
            centre = np.array([x, y])
            under = [
                float(box_high[2])
                for box_low, box_high in inside
                if np.all(box_low[:2] < centre + half) and np.all(box_high[:2] > centre - half)
            ]
            spots.append((centre, max([0.0, *under])))
    return sorted(spots, key=lambda spot: (round(spot[1], 3), float(np.linalg.norm(spot[0] - area.centre))))


def _carry(world: World, motion: Motion, body: int, destination: str, yaw: float) -> bool:
    """Bring the held object's centre over the lowest spot of its destination (:func:`release_spots`, the first one
    the arm reaches), its lowest point ``CARRY_GAP`` above the floor there and above whatever lies there already.
    Over the drop region, lower it until it is ``sim.release_clearance`` above the table or touches something; over
    the secondary bin, release it where it arrived, so that an occluder falls in over the walls as it always did.
    Then open the fingers and wait until it is at rest, at most ``sim.release_max_seconds``. Returns whether it came
    to rest. Only the carry's transit may be kinematic (``sim.kinematic_carry``); the lowering, release and fall run
    in physics."""
    config = world.config
    p, robot = world.physics.p, world.panda.body
    area = world.drop_region if destination == "drop_region" else world.secondary_bin.inner
    floor = 0.0 if destination == "drop_region" else world.secondary_bin.wall_top
    tool_position, _ = world.panda.tool_pose()
    below_tool = float(tool_position[2] - world.aabb(body)[0][2])  # the held object's lowest point under the tool
    # A long object held near one end (a banana) is placed by its centre, not by where the pads hold it.
    offset = world.pose(body)[0][:2] - tool_position[:2]
    # What was put there before may stand higher than the floor: the carry arrives above it.
    overs = [
        np.array([*(spot - offset), max(floor, height) + CARRY_GAP + below_tool])
        for spot, height in release_spots(world, body, area)
    ]
    joints = None
    for over in overs if config.kinematic_carry else []:
        if (joints := motion.solve(over, yaw, HOME_JOINTS)) is not None:
            break
    else:
        over = overs[0]  # none reached kinematically (or an all-physics carry): the lowest spot, in physics
    target_xy = over[:2]
    with world.in_phase("grasp.carry"):
        if config.kinematic_carry and joints is not None:
            # Keep the object's pose relative to the tool while the arm jumps: the lift already proved the grasp.
            object_position, object_orientation = world.pose(body)
            tool_inverse = p.invertTransform(tool_position.tolist(), world.panda.tool_pose()[1].tolist())
            relative = p.multiplyTransforms(*tool_inverse, object_position.tolist(), object_orientation.tolist())
            motion.jump(joints)
            new_tool, new_orientation = world.panda.tool_pose()
            position, orientation = p.multiplyTransforms(new_tool.tolist(), new_orientation.tolist(), *relative)
            p.resetBasePositionAndOrientation(body, position, orientation)
            p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])
            motion.settle_arm(joints, max_steps=12)
        else:
            high = np.array([*tool_position[:2], max(config.transit_height + 0.05, over[2])])
            motion.line(high, yaw, config.transit_speed)
            motion.line([*target_xy, high[2]], yaw, config.transit_speed)
            motion.line(over, yaw, config.transit_speed)

    def touches() -> bool:  # lowered onto an earlier object, it would be pressed out of the pads and flung
        return any(contact[2] != robot for contact in p.getContactPoints(bodyA=body))

    if destination == "drop_region":
        with world.in_phase("grasp.lower"):
            release = np.array([*target_xy, floor + config.release_clearance + below_tool])
            motion.line(release, yaw, config.lift_speed, stop=touches)
    # Once the fingers open nothing is held: the actions' solver iterations from here on.
    world.physics.set_solver_iterations(config.action_solver_iterations)
    with world.in_phase("grasp.release"):
        motion.fingers(FINGER_OPEN, max_steps=OPEN_STEPS)
        position, _ = world.panda.tool_pose()
        motion.line(
            [*position[:2], position[2] + RETREAT_HEIGHT],
            yaw,
            config.lift_speed,
            max_extra_steps=0,
            stop=motion.free if _ends_early(config) else None,
        )
    with world.in_phase("grasp.rest"):
        for _ in range(int(round(config.release_max_seconds / config.time_step))):
            if world.body_at_rest(body):
                return True
            motion.step()
    return world.body_at_rest(body)

"""The physics world: table, main and secondary bins, drop region, Panda, camera, and the heaps (paper §VI-A/B).

World frame: z up, z = 0 the table top, the Panda's base at the origin, the main bin in front of it (+x).
A :class:`World` owns one PyBullet client (plus the Panda's IK twin) for its whole life; each trial rebuilds the
scene with ``resetSimulation``, which keeps memory flat across episodes.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from mssearch.sim.camera import Camera, Frame
from mssearch.sim.cell import BinGeometry, DropRegion, WorkCell
from mssearch.sim.client import Physics
from mssearch.sim.gripper import FINGER_OPEN
from mssearch.sim.objects import ObjectKind, ObjectSet, UrdfKind, check_loadable
from mssearch.sim.panda import HOME_JOINTS, Panda

BIN_COLOR = (0.55, 0.55, 0.6, 1.0)
DROP_COLOR = (0.1, 0.8, 0.2, 1.0)
TABLE_SIZE = (1.6, 2.0, 0.05)
# Objects farther than this from the origin, or with a non-finite pose, have left the world (a sim fault).
WORLD_RADIUS = 5.0
# A heap whose target settles outside the bin is no trial: it is built again from the same seed's next stream.
MAX_REBUILDS = 10


@dataclass
class ObjectState:
    """An object of the heap: body id, kind name, pose (world, m, xyzw)."""

    body: int
    name: str
    position: list[float]
    orientation: list[float]


@dataclass
class Trial:
    """A settled heap (paper §VI-B): the target's body id, every object, and what the settle did. ``rebuilds``:
    how many heaps of this seed were built before, because their target settled outside the bin."""

    seed: int
    heap: int
    target: int
    target_name: str
    objects: list[ObjectState]
    outside_bin: list[str]
    settle_steps: int
    settled: bool
    build_seconds: float
    rebuilds: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Box2D:
    """An axis-aligned rectangle on the table (x/y min and max, m)."""

    low: np.ndarray
    high: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        return (self.low + self.high) / 2.0

    def contains(self, point: Sequence[float], tolerance: float = 0.0) -> bool:
        return bool(
            np.all(np.asarray(point[:2]) >= self.low - tolerance)
            and np.all(np.asarray(point[:2]) <= self.high + tolerance)
        )


@dataclass
class Bin:
    """A built bin: its fixed body, inner floor rectangle and heights (m)."""

    body: int
    inner: Box2D
    outer: Box2D
    floor_top: float
    wall_top: float
    config: BinGeometry = field(repr=False)


def build_bin(physics: Physics, config: BinGeometry) -> Bin:
    """An open box from five boxes: floor and walls at least 1 cm thick (thinner floors let objects tunnel)."""
    cx, cy = config.center
    sx, sy = config.inner_size
    wall, floor, height = config.wall_thickness, config.floor_thickness, config.wall_height
    boxes = [
        ((cx, cy, floor / 2), (sx + 2 * wall, sy + 2 * wall, floor)),
        ((cx + (sx + wall) / 2, cy, floor + height / 2), (wall, sy + 2 * wall, height)),
        ((cx - (sx + wall) / 2, cy, floor + height / 2), (wall, sy + 2 * wall, height)),
        ((cx, cy + (sy + wall) / 2, floor + height / 2), (sx, wall, height)),
        ((cx, cy - (sy + wall) / 2, floor + height / 2), (sx, wall, height)),
    ]
    body = physics.static_boxes(boxes, BIN_COLOR)
    centre = np.array([cx, cy])
    half = np.array([sx, sy]) / 2
    return Bin(
        body,
        Box2D(centre - half, centre + half),
        Box2D(centre - half - wall, centre + half + wall),
        floor,
        floor + height,
        config,
    )


@dataclass
class StepLedger:
    """Physics steps and their wall seconds per phase (``World.phase``: ``settle``, ``push.line``, ``grasp.lift``,
    ...), counted since the world was built or :meth:`clear` was called: what ``mssearch bench profile`` reports."""

    steps: Counter = field(default_factory=Counter)
    seconds: Counter = field(default_factory=Counter)

    def add(self, phase: str, seconds: float) -> None:
        self.steps[phase] += 1
        self.seconds[phase] += seconds

    def clear(self) -> None:
        self.steps.clear()
        self.seconds.clear()


def build_rim(physics: Physics, region: DropRegion) -> int:
    """The drop region's rim: four boxes on the table around the region, so that the region inside stays
    ``region.size``."""
    cx, cy = region.center
    sx, sy = region.size
    wall, height = region.rim_thickness, region.rim_height
    boxes = [
        ((cx + (sx + wall) / 2, cy, height / 2), (wall, sy + 2 * wall, height)),
        ((cx - (sx + wall) / 2, cy, height / 2), (wall, sy + 2 * wall, height)),
        ((cx, cy + (sy + wall) / 2, height / 2), (sx, wall, height)),
        ((cx, cy - (sy + wall) / 2, height / 2), (sx, wall, height)),
    ]
    return physics.static_boxes(boxes, BIN_COLOR)


class World:
    """One simulated work cell. Build it once per worker; call :meth:`new_trial` for each episode."""

    def __init__(
        self, config: WorkCell, object_set: ObjectSet, object_scale: float = 1.0, object_mass: float | None = None
    ) -> None:
        self.config = config
        self.object_set = object_set
        self.object_scale = object_scale
        self.object_mass = object_mass
        self.physics = Physics(gui=config.gui, time_step=config.time_step)
        self.twin = Physics(gui=False, time_step=config.time_step)
        self.camera = Camera(config.camera)
        self.objects: dict[int, str] = {}
        self.target: int = -1
        self.sim_steps = 0
        self.phase = "idle"
        self.ledger = StepLedger()
        self._static_layer: Frame | None = None
        self._build()

    # ----------------------------------------------------------------- building
    def _build(self) -> None:
        """Reset the client and build the static scene and the robot."""
        physics = self.physics
        physics.reset()
        p = physics.p
        self.table = physics.static_boxes([((0.3, 0.0, -TABLE_SIZE[2] / 2), TABLE_SIZE)], (0.8, 0.75, 0.65, 1.0))
        self.bin = build_bin(physics, self.config.bin)
        self.secondary_bin = build_bin(physics, self.config.secondary_bin)
        region = self.config.drop_region
        self.drop_region = Box2D(
            np.asarray(region.center) - np.asarray(region.size) / 2,
            np.asarray(region.center) + np.asarray(region.size) / 2,
        )
        drop_marker = physics.visual_box((*region.center, 0.0005), (*region.size, 0.001), DROP_COLOR)
        self.drop_tray = build_rim(physics, region) if region.rim_height > 0 else None
        solid = [b for b in (self.table, self.bin.body, self.secondary_bin.body, self.drop_tray) if b is not None]
        for body in solid:
            p.changeDynamics(body, -1, lateralFriction=0.6)
        statics = [*solid, drop_marker]
        self.panda = Panda(physics, self.twin)
        # The bins again in the IK twin, which holds the Panda and nothing else: the robot's own model of the cell,
        # where a grasp's kinematic pre-check can be asked without touching this world (primitives.grasp_reach).
        self.twin_bins = [
            build_bin(self.twin, bin_config).body for bin_config in (self.config.bin, self.config.secondary_bin)
        ]
        for finger in (9, 10):
            p.changeDynamics(self.panda.body, finger, lateralFriction=self.config.finger_friction)
        self._colors = {body: _colors(p, body) for body in (*statics, self.panda.body)}
        self._statics = statics
        self.objects = {}
        self.target = -1
        if self._static_layer is None and not self.physics.gui:
            with self.hidden([self.panda.body]):
                self._static_layer = self.camera.render(self.physics)

    def check_objects(self) -> None:
        """Load every URDF kind once so that a model that does not load fails now, naming its file."""
        if check_loadable(self.object_set, self.physics, self.object_scale):
            self._build()

    def close(self) -> None:
        self.physics.close()
        self.twin.close()

    # ----------------------------------------------------------------- trials
    def new_trial(self, seed: int, heap: int) -> Trial:
        """Build the heap of ``seed`` (paper §VI-B): a random target, random others up to ``heap`` (without
        replacement), placed collision-free at increasing heights above the bin, dropped together, settled for
        at most ``sim.settle_max_seconds`` (stopping early once every object is at rest).
        The target is the first kind of :meth:`ObjectSet.draw` (uniform over the kinds that may be targets).

        A heap whose target settles outside the bin is not a trial: it is built again, deterministically, from the
        seed's next random stream (at most ``MAX_REBUILDS`` times; ``Trial.rebuilds`` counts them). The first
        stream is the one every earlier version used, so heaps that needed no rebuild are unchanged."""
        if heap > len(self.object_set):
            raise ValueError(f"heap={heap} exceeds the object set's {len(self.object_set)} kinds")
        start = time.perf_counter()
        for rebuild in range(MAX_REBUILDS + 1):
            steps, settled = self._build_heap(seed, heap, rebuild)
            if self.in_bin(self.target):
                break
        return Trial(
            seed=seed,
            heap=heap,
            target=self.target,
            target_name=self.objects[self.target],
            objects=self.object_states(),
            outside_bin=[self.objects[body] for body in self.objects if not self.in_bin(body)],
            settle_steps=steps,
            settled=settled,
            build_seconds=time.perf_counter() - start,
            rebuilds=rebuild,
        )

    def _build_heap(self, seed: int, heap: int, rebuild: int) -> tuple[int, bool]:
        """Drop the heap of ``seed``'s stream ``rebuild`` and settle it; returns the settle's (steps, at rest)."""
        self._build()
        key = (heap,) if rebuild == 0 else (heap, rebuild)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
        kinds = self.object_set.draw(rng, heap)
        self.physics.set_solver_iterations(self.config.settle_solver_iterations)
        for order, kind in enumerate(kinds):
            body = self._place(kind, order, rng)
            self.objects[body] = kind.name
        self.target = next(iter(self.objects))
        steps, settled = self.settle(self.config.settle_max_seconds)
        # Fewer solver iterations during actions than while settling: the same outcomes, faster (docs/design.md).
        self.physics.set_solver_iterations(self.config.action_solver_iterations)
        return steps, settled

    def save_state(self) -> int:
        """Save the physics state in memory (PyBullet ``saveState``): a heap built once for many grasp trials.
        Valid until the next :meth:`new_trial` or :meth:`arrange`, which reset the simulation."""
        return int(self.physics.p.saveState())

    def save_state_file(self, path: str | Path) -> str:
        """Save the physics state to a ``.bullet`` file (PyBullet ``saveBullet``, under a millisecond for a heap of
        20): another world holding the same bodies (the same trial built there) restores it with
        :meth:`restore_state`, so that trials run there leave this world untouched. Give every state a path of its
        own: PyBullet keeps a restored file in memory by its name (about 0.2 MB for a heap of 20), and a second
        restore from that name gives the first file's state, whatever the file holds now."""
        self.physics.p.saveBullet(str(path))
        return str(path)

    def discard_state(self, state: int) -> None:
        """Free a state of :meth:`save_state`."""
        self.physics.p.removeState(state)

    def restore_state(self, state: int | str) -> None:
        """Return to a state of :meth:`save_state` (an id) or :meth:`save_state_file` (a path, possibly written by
        another world with the same bodies), the arm at home and the fingers open: positions and velocities
        come back, the motors' targets (which a state does not hold) are set again. Restore before every trial,
        the first included: a trial run straight after saving differs by millimetres from one after restoring.

        A state does not hold the contact manifolds either, whose cached impulses warm-start the solver: restored as
        they were left, they carry the previous trial into the next, and a grasp whose fingers arrive within
        millimetres of the heap (``sim.approach_clearance``) came out differently depending on which trials ran
        before it. So every object leaves the collision world and comes back (Bullet's default filter: group 1, all
        masks), which drops its manifolds: each trial starts from the same cold contacts."""
        p = self.physics.p
        if isinstance(state, str):
            p.restoreState(fileName=state)
        else:
            p.restoreState(stateId=state)
        for body in self.objects:
            p.setCollisionFilterGroupMask(body, -1, 0, 0)
        p.performCollisionDetection()
        for body in self.objects:
            p.setCollisionFilterGroupMask(body, -1, 1, -1)
        self.panda.set_joints(HOME_JOINTS)
        self.panda.set_fingers(FINGER_OPEN)

    def arrange(
        self, placements: Sequence[tuple[ObjectKind | UrdfKind, Sequence[float], Sequence[float]]], target: int = 0
    ) -> Trial:
        """A hand-made scene: spawn each ``(kind, position, orientation)`` (world, m, xyzw) and settle it; the
        ``target``-th placement becomes the target. For tests and scripted experiments."""
        start = time.perf_counter()
        self._build()
        self.physics.set_solver_iterations(self.config.settle_solver_iterations)
        bodies = []
        for kind, position, orientation in placements:
            body = kind.spawn(self.physics, position, orientation, self.object_scale)
            self._set_dynamics(body)
            self.objects[body] = kind.name
            bodies.append(body)
        self.target = bodies[target]
        steps, settled = self.settle(self.config.settle_max_seconds)
        self.physics.set_solver_iterations(self.config.action_solver_iterations)
        return Trial(
            -1,
            len(bodies),
            self.target,
            self.objects[self.target],
            self.object_states(),
            [self.objects[b] for b in bodies if not self.in_bin(b)],
            steps,
            settled,
            time.perf_counter() - start,
        )

    def _set_dynamics(self, body: int) -> None:
        # A little rolling and spinning friction lets balls and fruit come to rest instead of rolling forever.
        self.physics.p.changeDynamics(
            body, -1, lateralFriction=self.config.object_friction, rollingFriction=0.002, spinningFriction=0.002
        )
        if self.object_mass is not None:
            self.physics.p.changeDynamics(body, -1, mass=self.object_mass)

    def _place(self, kind: ObjectKind | UrdfKind, order: int, rng: np.random.Generator) -> int:
        """Spawn ``kind`` above the bin, free of the objects already placed; higher for later objects."""
        config = self.config
        margin = config.spawn_margin
        low, high = self.bin.inner.low + margin, self.bin.inner.high - margin
        height = self.bin.floor_top + config.spawn_height + order * config.spawn_layer_height
        p = self.physics.p
        body = -1
        for attempt in range(60):
            position = [*rng.uniform(low, high), height + (attempt // 15) * config.spawn_layer_height]
            orientation = random_quaternion(rng)
            if body < 0:
                body = kind.spawn(self.physics, position, orientation, self.object_scale)
                self._set_dynamics(body)
            else:
                p.resetBasePositionAndOrientation(body, position, orientation)
            if not any(p.getClosestPoints(body, other, 0.005) for other in self.objects):
                break
        return body

    def settle(self, max_seconds: float) -> tuple[int, bool]:
        """Step until every object is at rest (linear speed < ``sim.rest_speed`` m/s, angular speed times 5 cm
        below it) or ``max_seconds`` of simulated time pass; returns (steps, at rest)."""
        max_steps = int(round(max_seconds / self.config.time_step))
        check_every = max(1, int(round(0.1 / self.config.time_step)))
        with self.in_phase("settle"):
            for step in range(1, max_steps + 1):
                self.step()
                if step % check_every == 0 and self.at_rest():
                    return step, True
        return max_steps, self.at_rest()

    def step(self) -> None:
        """One physics step (``sim.time_step`` seconds), counted in ``sim_steps`` and in the ledger's phase."""
        start = time.perf_counter()
        self.physics.step()
        self.ledger.add(self.phase, time.perf_counter() - start)
        self.sim_steps += 1

    @contextlib.contextmanager
    def in_phase(self, phase: str) -> Iterator[None]:
        """Count the steps taken inside the block under ``phase`` (nested blocks: the innermost)."""
        outer, self.phase = self.phase, phase
        try:
            yield
        finally:
            self.phase = outer

    def at_rest(self) -> bool:
        """Every object is at rest (:meth:`body_at_rest`)."""
        return all(self.body_at_rest(body) for body in self.objects)

    def body_at_rest(self, body: int) -> bool:
        """Linear speed below ``sim.rest_speed`` (m/s) and angular speed times 5 cm below it too."""
        linear, angular = self.physics.p.getBaseVelocity(body)
        return bool(
            np.linalg.norm(linear) <= self.config.rest_speed
            and np.linalg.norm(angular) * 0.05 <= self.config.rest_speed
        )

    # ----------------------------------------------------------------- queries
    def pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        position, orientation = self.physics.p.getBasePositionAndOrientation(body)
        return np.array(position), np.array(orientation)

    def poses(self) -> np.ndarray:
        """Every object's pose as rows (body, x, y, z, qx, qy, qz, qw): what :meth:`show_poses` takes."""
        return np.array([[body, *self.pose(body)[0], *self.pose(body)[1]] for body in self.objects], np.float64)

    def show_poses(self, poses: np.ndarray) -> None:
        """Put each object at a pose of :meth:`poses`, for a stored state to be rendered again (the grasp labels'
        crops rebuilt from their compact form, ``mssearch/rl/grasp/labels.py``). No physics runs; a trial never
        calls it, and nothing is executed from the posed heap: it is a picture of a state, not a state."""
        for row in np.asarray(poses, np.float64):
            body = int(row[0])
            if body not in self.objects:
                raise ValueError(f"body {body} is not an object of this trial (objects: {sorted(self.objects)})")
            self.physics.p.resetBasePositionAndOrientation(body, row[1:4].tolist(), row[4:8].tolist())

    def object_states(self) -> list[ObjectState]:
        states = []
        for body, name in self.objects.items():
            position, orientation = self.pose(body)
            states.append(ObjectState(body, name, position.tolist(), orientation.tolist()))
        return states

    def aabb(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        low, high = self.physics.p.getAABB(body, -1)
        return np.array(low), np.array(high)

    def in_bin(self, body: int) -> bool:
        """The object's centre lies over the main bin's floor and not below it."""
        position, _ = self.pose(body)
        return self.bin.inner.contains(position, tolerance=0.01) and position[2] > self.bin.floor_top - 0.02

    def in_secondary_bin(self, body: int) -> bool:
        position, _ = self.pose(body)
        return self.secondary_bin.inner.contains(position, tolerance=0.01) and position[2] > -0.02

    def in_drop_region(self, body: int) -> bool:
        """The object's centre lies over the drop region and it rests low on the table (not carried)."""
        position, _ = self.pose(body)
        return self.drop_region.contains(position) and -0.02 < position[2] < 0.15

    def target_in_drop_region(self) -> bool:
        return self.in_drop_region(self.target)

    def target_left_bin(self) -> bool:
        """The target is neither in the main bin nor in the drop region (paper §VI-B's failure)."""
        return not self.in_bin(self.target) and not self.in_drop_region(self.target)

    def objects_in_bin(self) -> list[int]:
        return [body for body in self.objects if self.in_bin(body)]

    def faults(self) -> list[str]:
        """Objects with a non-finite pose or far out of the world (recorded, not crashed on)."""
        faults = []
        for body, name in self.objects.items():
            position, orientation = self.pose(body)
            if not (np.all(np.isfinite(position)) and np.all(np.isfinite(orientation))):
                faults.append(f"{name}: non-finite pose")
            elif np.linalg.norm(position) > WORLD_RADIUS or position[2] < -1.0:
                faults.append(f"{name}: left the world")
        return faults

    # ----------------------------------------------------------------- perception
    def render(self, hide_robot: bool = True) -> Frame:
        """Render the camera; with ``hide_robot`` the Panda is transparent (it is not part of the observation,
        and rendering its triangles costs a fifth of a frame even out of view).

        The static scene (table, bins, drop region) never moves and the camera is fixed, so it is rendered once
        per world, when it is built; each frame renders only what moves and takes, pixel by pixel, the nearer of
        the two (:func:`nearer`, a z-buffer merge). Depth and segmentation come out identical to a render of the
        whole scene (a test checks it); a frame costs about a third (the table alone, a box larger than the view,
        is half of a whole render in TinyRenderer). In the GUI the whole scene renders, robot included."""
        if self.physics.gui:
            return self.camera.render(self.physics)
        with self.hidden([*self._statics, *([self.panda.body] if hide_robot else [])]):
            moving = self.camera.render(self.physics)
        return nearer(self._static_layer, moving)

    @contextlib.contextmanager
    def hidden(self, bodies: Sequence[int]) -> Iterator[None]:
        """Make the static bodies or the robot in ``bodies`` transparent (alpha 0: left out of the render) for the
        block's duration, then give them their colours back."""
        p = self.physics.p
        for body in bodies:
            for link in self._colors[body]:
                p.changeVisualShape(body, link, rgbaColor=[0, 0, 0, 0])
        try:
            yield
        finally:
            for body in bodies:
                for link, color in self._colors[body].items():
                    p.changeVisualShape(body, link, rgbaColor=list(color))

    def bin_bottom_pixels(self) -> np.ndarray:
        """Pixels (u, v) of the main bin floor's four inner corners, as the camera sees them (4, 2)."""
        low, high = self.bin.inner.low, self.bin.inner.high
        corners = np.array([[low[0], low[1]], [high[0], low[1]], [high[0], high[1]], [low[0], high[1]]], dtype=float)
        points = np.column_stack([corners, np.full(4, self.bin.floor_top)])
        uv, _ = self.camera.project(points)
        return uv

    def visible_masks(self, frame: Frame) -> dict[int, np.ndarray]:
        """Boolean visible mask per object still in the scene (``segmentation == body``)."""
        return {body: frame.segmentation == body for body in self.objects}

    def visible_areas(self, frame: Frame) -> dict[int, int]:
        """Visible pixels per object id."""
        counts = np.bincount(frame.segmentation[frame.segmentation >= 0].ravel())
        return {body: int(counts[body]) if body < len(counts) else 0 for body in self.objects}


def _colors(p, body: int) -> dict[int, list[float]]:
    """The colour of each link of ``body`` that has a visual shape (a link's shapes share one colour here)."""
    return {shape[1]: list(shape[7]) for shape in p.getVisualShapeData(body)}


def nearer(far: Frame, near: Frame) -> Frame:
    """Pixel by pixel, whichever of two renders of the same camera is nearer (a z-buffer merge of opaque layers,
    shadows off); a tie, which needs a moving surface at exactly a static one's depth, goes to ``far``."""
    first = far.depth <= near.depth
    return Frame(
        np.where(first[..., None], far.rgb, near.rgb),
        np.where(first, far.depth, near.depth),
        np.where(first, far.segmentation, near.segmentation),
    )


def random_quaternion(rng: np.random.Generator) -> list[float]:
    """A uniformly random rotation (xyzw), Shoemake's method."""
    u1, u2, u3 = rng.uniform(size=3)
    return [
        math.sqrt(1 - u1) * math.sin(2 * math.pi * u2),
        math.sqrt(1 - u1) * math.cos(2 * math.pi * u2),
        math.sqrt(u1) * math.sin(2 * math.pi * u3),
        math.sqrt(u1) * math.cos(2 * math.pi * u3),
    ]

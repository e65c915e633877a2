"""The work cell's physical constants: what the world is built of and how its primitives move.

A user sets a few of these (``sim.*`` in the config: the GUI, the time step, kinematic transit and carry, early
ends, the descent and push speeds, the grasp's solver iterations, the camera's resolution); the rest are the cell
itself (the bins, the drop region, the camera's pose, frictions, spawn and settle rules, transit heights), chosen
once and documented in ``docs/design.md``. :class:`WorkCell` holds them all, frozen; ``WorkCell().with_settings``
applies the user's. Code that needs another cell (a test with a low bin wall) builds one with
``dataclasses.replace``. Lengths in m, times in s; world frame: z up, origin at the Panda's base on the table top.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

from mssearch.config import CameraConfig, SimConfig


@dataclass(frozen=True)
class CameraPose:
    """A RealSense D435-like depth camera looking straight down at the main bin (paper §VI-A).

    ``fov_v_deg`` 63.9 with 640x480 gives fx = fy ~ 385 px, the D435 depth stream's intrinsics.
    ``position`` is the optical centre in the world frame; ``target`` the point it looks at; ``up`` the world
    direction that points to the top of the image.
    """

    width: int = CameraConfig.width  # the user's settings' defaults are the schema's (one source of defaults)
    height: int = CameraConfig.height
    fov_v_deg: float = 63.9
    near: float = 0.1
    far: float = 2.0
    position: tuple[float, float, float] = (0.5, 0.0, 0.62)
    target: tuple[float, float, float] = (0.5, 0.0, 0.0)
    up: tuple[float, float, float] = (1.0, 0.0, 0.0)


@dataclass(frozen=True)
class BinGeometry:
    """An open box on the table: ``inner_size`` is the floor's free area (x, y); walls stand around it."""

    center: tuple[float, float] = (0.5, 0.0)
    inner_size: tuple[float, float] = (0.40, 0.50)
    wall_height: float = 0.12
    wall_thickness: float = 0.02
    floor_thickness: float = 0.02


@dataclass(frozen=True)
class DropRegion:
    """The target's drop region: a marked rectangle on the table (x, y centre and size), drawn in green, inside a
    rim ``rim_height`` high and ``rim_thickness`` thick (a shallow tray, so that a released target that rolls stays
    in it; 0: a flat marked region)."""

    center: tuple[float, float] = (0.35, 0.45)
    size: tuple[float, float] = (0.20, 0.20)
    rim_height: float = 0.03
    rim_thickness: float = 0.01


@dataclass(frozen=True)
class WorkCell:
    """The physics world and the motion primitives (``mssearch/sim/``).

    Free-space transit and the carry after a proven lift may be kinematic (``kinematic_*``); every contact with the
    heap is physics. ``early_end`` (with kinematic transit): a push's retreat and a lift that caught nothing stop
    once no object touches the robot, and the heap settles until at rest instead of the motion's fixed tail. The
    kinematic part of a descent comes within ``approach_clearance`` of the nearest body. Solver iterations:
    ``settle_*`` while a heap settles, ``action_*`` during pushes, transit and from a grasp's release on,
    ``grasp_*`` from a grasp's squeeze to its release. A delivered target is lowered until its lowest point is
    ``release_clearance`` above the drop region before the fingers open; a released object is judged once at rest
    (at most ``release_max_seconds`` later). ``docs/design.md`` says why each default is what it is.
    """

    gui: bool = SimConfig.gui  # the user's settings' defaults are the schema's (one source of defaults)
    time_step: float = SimConfig.time_step
    settle_solver_iterations: int = 50
    action_solver_iterations: int = 20
    grasp_solver_iterations: int = SimConfig.grasp_solver_iterations
    settle_max_seconds: float = 5.0
    rest_speed: float = 0.01
    spawn_margin: float = 0.06
    spawn_height: float = 0.06
    spawn_layer_height: float = 0.02
    object_friction: float = 0.8
    finger_friction: float = 1.0
    finger_force: float = 20.0
    kinematic_transit: bool = SimConfig.kinematic_transit
    kinematic_carry: bool = SimConfig.kinematic_carry
    early_end: bool = SimConfig.early_end
    transit_height: float = 0.32
    push_speed: float = SimConfig.push_speed
    push_height: float = 0.015
    descend_speed: float = SimConfig.descend_speed
    lift_speed: float = 0.4
    lift_height: float = 0.15
    release_clearance: float = 0.01
    release_max_seconds: float = 3.0
    transit_speed: float = 0.5
    approach_clearance: float = 0.003
    ik_every: int = 8
    camera: CameraPose = field(default_factory=CameraPose)
    bin: BinGeometry = field(default_factory=BinGeometry)
    secondary_bin: BinGeometry = field(
        default_factory=lambda: BinGeometry(center=(0.45, -0.475), inner_size=(0.30, 0.30), wall_height=0.08)
    )
    drop_region: DropRegion = field(default_factory=DropRegion)

    def with_settings(self, settings: Any) -> WorkCell:
        """This cell with a user's ``sim`` settings (``config.SimConfig``: every field it has of this cell's, and
        its ``camera.width`` / ``camera.height``)."""
        own = {item.name for item in fields(self)} - {"camera"}
        given = {item.name: getattr(settings, item.name) for item in fields(settings) if item.name in own}
        camera = replace(self.camera, width=int(settings.camera.width), height=int(settings.camera.height))
        return replace(self, **given, camera=camera)

    def with_camera(self, width: int, height: int) -> WorkCell:
        """This cell rendering at ``width`` x ``height`` (the push env's smaller camera)."""
        return replace(self, camera=replace(self.camera, width=int(width), height=int(height)))


# The cell every transit and the learned push's planning assume (``WorkCell.transit_height``).
TRANSIT_HEIGHT = WorkCell.transit_height

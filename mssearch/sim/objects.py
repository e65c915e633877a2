"""Object sets: a built-in YCB-like set generated from primitive and mesh shapes, and a URDF-folder loader.

The built-in set needs no download: each kind is a compound of boxes, cylinders, spheres and generated convex
ellipsoid meshes with the outer dimensions (metres) and mass (kilograms) of the real YCB object (Calli et al.,
2017; the values of the YCB object list, rounded). Concave objects (mug, bowl) are compounds of wall segments.

A kind only describes geometry; :meth:`ObjectKind.spawn` takes the physics handle, so this module never imports
pybullet itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mssearch.config import ConfigError

if TYPE_CHECKING:
    from mssearch.sim.client import Physics


class ObjectSetError(ConfigError):
    """A URDF folder that holds no model, or a model that does not load; one line naming it."""


@dataclass(frozen=True)
class Part:
    """One convex piece of an object, in the object's frame (centre ``position``, ``orientation`` xyzw).

    ``shape`` is ``box`` (``size`` = full x, y, z), ``cylinder`` (``size`` = diameter, -, height along z),
    ``capsule`` (``size`` = diameter, -, length of the straight part along z), ``sphere`` (``size`` = diameter)
    or ``ellipsoid`` (``size`` = full x, y, z; a generated convex mesh, only as a kind's single part).
    """

    shape: str
    size: tuple[float, float, float]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class ObjectKind:
    """A built-in object: name, mass (kg), colour (rgba) and convex parts."""

    name: str
    mass: float
    color: tuple[float, float, float, float]
    parts: tuple[Part, ...]

    def spawn(
        self, physics: Physics, position: Sequence[float], orientation: Sequence[float], scale: float = 1.0
    ) -> int:
        """Create the body at ``position`` (world, m) with ``orientation`` (xyzw); return its body id."""
        return physics.create_compound(self, position, orientation, scale)

    @property
    def half_extents(self) -> np.ndarray:
        """Half of the axis-aligned bounding box of all parts in the object's frame (m)."""
        corners = []
        for part in self.parts:
            half = np.array(part.size) / 2.0
            if part.shape == "cylinder":
                half = np.array([part.size[0], part.size[0], part.size[2]]) / 2.0
            elif part.shape == "capsule":
                half = np.array([part.size[0], part.size[0], part.size[2] + part.size[0]]) / 2.0
            elif part.shape == "sphere":
                half = np.array([part.size[0]] * 3) / 2.0
            rotation = _quaternion_matrix(part.orientation)
            extent = np.abs(rotation) @ half
            corners.append(np.array(part.position) + extent)
            corners.append(np.array(part.position) - extent)
        stacked = np.stack(corners)
        return (stacked.max(axis=0) - stacked.min(axis=0)) / 2.0


@dataclass(frozen=True)
class UrdfKind:
    """A model from a URDF file; ``name`` is its folder's name."""

    name: str
    path: Path
    mass: float | None = None
    color: tuple[float, float, float, float] | None = None

    def spawn(
        self, physics: Physics, position: Sequence[float], orientation: Sequence[float], scale: float = 1.0
    ) -> int:
        """Load the URDF at ``position``/``orientation`` (world, m, xyzw); return its body id."""
        return physics.load_urdf_object(self.path, position, orientation, scale, self.mass)


@dataclass
class ObjectSet:
    """The kinds that heaps draw from (without replacement), by name; ``targets`` names the kinds that may be the
    target (paper §VI-B: a random target, then random others), ``None`` for every kind."""

    kinds: list[ObjectKind | UrdfKind] = field(default_factory=list)
    targets: frozenset[str] | None = None

    def __len__(self) -> int:
        return len(self.kinds)

    def may_be_target(self, kind: ObjectKind | UrdfKind) -> bool:
        return self.targets is None or kind.name in self.targets

    def draw(self, rng: np.random.Generator, heap: int) -> list[ObjectKind | UrdfKind]:
        """``heap`` distinct kinds in a random order, the target first: the first drawn kind that may be a target,
        moved to the front. When none may be (a short ``objects.targets`` list), the last drawn kind is replaced by
        a random one of the targets. So the target is uniform over the possible targets, and a draw whose first
        kind may be a target is the same heap whatever the target list."""
        chosen = rng.choice(len(self.kinds), size=heap, replace=False)
        kinds = [self.kinds[int(index)] for index in chosen]
        first = next((i for i, kind in enumerate(kinds) if self.may_be_target(kind)), None)
        if first is None:
            targets = [kind for kind in self.kinds if self.may_be_target(kind)]  # none of them was drawn
            if not targets:
                raise ValueError("the object set has no kind that may be a target (objects.targets)")
            first = len(kinds) - 1
            kinds[first] = targets[int(rng.integers(len(targets)))]
        kinds.insert(0, kinds.pop(first))
        return kinds

    def with_targets(self, targets: Sequence[str] | None) -> ObjectSet:
        """This set with its targets chosen by ``objects.targets``: ``None`` keeps the set's own, ``[all]`` makes
        every kind a possible target, a list of names exactly those kinds (an unknown name is an error)."""
        if targets is None:
            return self
        names = [str(name) for name in targets]
        if names == ["all"]:
            return ObjectSet(self.kinds, None)
        known = {kind.name for kind in self.kinds}
        unknown = [name for name in names if name not in known]
        if unknown or not names:
            bad = ",".join(unknown) if unknown else "[]"
            valid = ",".join(sorted(known))
            raise ObjectSetError(
                f"objects.targets={bad}: not a kind of the object set; valid: all or names from {valid}"
            )
        return ObjectSet(self.kinds, frozenset(names))


def _quaternion_matrix(quaternion: Sequence[float]) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = quaternion
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _about_z(angle: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2))


def _about_y(angle: float) -> tuple[float, float, float, float]:
    return (0.0, math.sin(angle / 2), 0.0, math.cos(angle / 2))


def ellipsoid_mesh(size: Sequence[float], rings: int = 8, segments: int = 12) -> tuple[list[list[float]], list[int]]:
    """Vertices (m) and triangle indices of an ellipsoid with full axes ``size`` centred at the origin."""
    radii = np.asarray(size, dtype=float) / 2.0
    vertices: list[list[float]] = [[0.0, 0.0, radii[2]]]
    for ring in range(1, rings):
        polar = math.pi * ring / rings
        for segment in range(segments):
            azimuth = 2 * math.pi * segment / segments
            vertices.append(
                [
                    radii[0] * math.sin(polar) * math.cos(azimuth),
                    radii[1] * math.sin(polar) * math.sin(azimuth),
                    radii[2] * math.cos(polar),
                ]
            )
    vertices.append([0.0, 0.0, -radii[2]])
    indices: list[int] = []
    bottom = len(vertices) - 1
    for segment in range(segments):
        following = (segment + 1) % segments
        indices += [0, 1 + segment, 1 + following]
        last_ring = 1 + (rings - 2) * segments
        indices += [bottom, last_ring + following, last_ring + segment]
    for ring in range(rings - 2):
        start = 1 + ring * segments
        for segment in range(segments):
            following = (segment + 1) % segments
            a, b = start + segment, start + following
            c, d = a + segments, b + segments
            indices += [a, c, b, b, c, d]
    return vertices, indices


def _box(
    name: str, size: tuple[float, float, float], mass: float, color: tuple[float, float, float, float]
) -> ObjectKind:
    return ObjectKind(name, mass, color, (Part("box", size),))


def _can(
    name: str, diameter: float, height: float, mass: float, color: tuple[float, float, float, float]
) -> ObjectKind:
    return ObjectKind(name, mass, color, (Part("cylinder", (diameter, 0.0, height)),))


def _ball(name: str, diameter: float, mass: float, color: tuple[float, float, float, float]) -> ObjectKind:
    return ObjectKind(name, mass, color, (Part("sphere", (diameter, 0.0, 0.0)),))


def _fruit(
    name: str, size: tuple[float, float, float], mass: float, color: tuple[float, float, float, float]
) -> ObjectKind:
    return ObjectKind(name, mass, color, (Part("ellipsoid", size),))


def _ring(diameter_bottom: float, diameter_top: float, height: float, wall: float, segments: int) -> list[Part]:
    """Wall segments of an open cylinder or cone (mug, bowl) standing on z = -height / 2 ... height / 2."""
    parts = []
    tilt = math.atan2((diameter_top - diameter_bottom) / 2.0, height)
    slant = math.hypot(height, (diameter_top - diameter_bottom) / 2.0)
    radius = (diameter_bottom + diameter_top) / 4.0 - wall / 2.0
    chord = 2 * math.pi * (diameter_top / 2.0) / segments * 1.05
    for index in range(segments):
        angle = 2 * math.pi * index / segments
        # Segment frame: x radial, tilted outward by `tilt` about the tangential axis.
        yaw = _quaternion_matrix(_about_z(angle))
        pitch = _quaternion_matrix(_about_y(tilt))
        rotation = yaw @ pitch
        quaternion = _matrix_quaternion(rotation)
        parts.append(
            Part(
                "box",
                (wall, chord, slant),
                (radius * math.cos(angle), radius * math.sin(angle), 0.0),
                quaternion,
            )
        )
    return parts


def _matrix_quaternion(matrix: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    w = math.sqrt(max(0.0, 1.0 + matrix[0, 0] + matrix[1, 1] + matrix[2, 2])) / 2.0
    x = math.copysign(
        math.sqrt(max(0.0, 1.0 + matrix[0, 0] - matrix[1, 1] - matrix[2, 2])) / 2.0, matrix[2, 1] - matrix[1, 2]
    )
    y = math.copysign(
        math.sqrt(max(0.0, 1.0 - matrix[0, 0] + matrix[1, 1] - matrix[2, 2])) / 2.0, matrix[0, 2] - matrix[2, 0]
    )
    z = math.copysign(
        math.sqrt(max(0.0, 1.0 - matrix[0, 0] - matrix[1, 1] + matrix[2, 2])) / 2.0, matrix[1, 0] - matrix[0, 1]
    )
    return (x, y, z, w)


def _mug() -> ObjectKind:
    height, diameter, wall = 0.082, 0.080, 0.006
    parts = [Part("cylinder", (diameter, 0.0, 0.008), (0.0, 0.0, -height / 2 + 0.004))]
    parts += _ring(diameter, diameter, height, wall, 10)
    parts.append(Part("box", (0.030, 0.012, 0.060), (diameter / 2 + 0.012, 0.0, 0.0)))
    return ObjectKind("mug", 0.118, (0.80, 0.15, 0.15, 1.0), tuple(parts))


def _bowl() -> ObjectKind:
    height, bottom, top, wall = 0.053, 0.100, 0.159, 0.006
    parts = [Part("cylinder", (bottom, 0.0, 0.008), (0.0, 0.0, -height / 2 + 0.004))]
    parts += _ring(bottom, top, height, wall, 12)
    return ObjectKind("bowl", 0.147, (0.85, 0.20, 0.20, 1.0), tuple(parts))


def _bottle(
    name: str,
    body: tuple[float, float, float],
    cap_diameter: float,
    cap_height: float,
    mass: float,
    color: tuple[float, float, float, float],
) -> ObjectKind:
    total = body[2] + cap_height
    parts = (
        Part("box", body, (0.0, 0.0, -total / 2 + body[2] / 2)),
        Part("cylinder", (cap_diameter, 0.0, cap_height), (0.0, 0.0, total / 2 - cap_height / 2)),
    )
    return ObjectKind(name, mass, color, parts)


def _banana() -> ObjectKind:
    # A curved chain of four capsules, 190 mm long and 36 mm thick, like YCB 011_banana.
    parts = []
    bend = 0.15
    for angle in (-0.42, -0.14, 0.14, 0.42):
        position = (bend * math.sin(angle), bend * (1 - math.cos(angle)) - 0.005, 0.0)
        # Capsule axis along the chain's tangent (local x after the yaw), laid flat.
        orientation = _matrix_quaternion(
            _quaternion_matrix(_about_z(angle)) @ _quaternion_matrix(_about_y(math.pi / 2))
        )
        parts.append(Part("capsule", (0.036, 0.0, 0.030), position, orientation))
    return ObjectKind("banana", 0.066, (0.95, 0.85, 0.20, 1.0), tuple(parts))


def builtin_kinds() -> list[ObjectKind]:
    """The built-in YCB-like set: 26 kinds with real YCB outer dimensions (m) and masses (kg)."""
    return [
        _box("cracker_box", (0.060, 0.158, 0.210), 0.411, (0.85, 0.15, 0.10, 1.0)),
        _box("sugar_box", (0.038, 0.089, 0.175), 0.514, (0.95, 0.90, 0.40, 1.0)),
        _box("pudding_box", (0.035, 0.110, 0.089), 0.187, (0.55, 0.35, 0.20, 1.0)),
        _box("gelatin_box", (0.028, 0.085, 0.073), 0.097, (0.85, 0.30, 0.40, 1.0)),
        _box("potted_meat_can", (0.050, 0.097, 0.082), 0.370, (0.25, 0.35, 0.75, 1.0)),
        _box("foam_brick", (0.050, 0.075, 0.050), 0.059, (0.85, 0.20, 0.20, 1.0)),
        _box("wood_block", (0.085, 0.085, 0.200), 0.729, (0.75, 0.60, 0.40, 1.0)),
        _box("rubiks_cube", (0.057, 0.057, 0.057), 0.252, (0.20, 0.60, 0.30, 1.0)),
        _box("sponge", (0.072, 0.114, 0.014), 0.006, (0.95, 0.75, 0.25, 1.0)),
        _can("tomato_soup_can", 0.066, 0.101, 0.349, (0.80, 0.10, 0.10, 1.0)),
        _can("tuna_fish_can", 0.085, 0.033, 0.171, (0.70, 0.70, 0.75, 1.0)),
        _can("master_chef_can", 0.102, 0.139, 0.414, (0.20, 0.30, 0.70, 1.0)),
        _can("large_marker", 0.018, 0.121, 0.016, (0.15, 0.15, 0.15, 1.0)),
        _bottle("mustard_bottle", (0.050, 0.085, 0.150), 0.025, 0.025, 0.603, (0.95, 0.85, 0.05, 1.0)),
        _bottle("bleach_cleanser", (0.065, 0.098, 0.210), 0.030, 0.040, 1.131, (0.90, 0.90, 0.95, 1.0)),
        _fruit("apple", (0.075, 0.075, 0.072), 0.068, (0.80, 0.10, 0.10, 1.0)),
        _fruit("orange", (0.073, 0.073, 0.070), 0.047, (0.95, 0.55, 0.10, 1.0)),
        _fruit("lemon", (0.054, 0.054, 0.068), 0.029, (0.95, 0.90, 0.20, 1.0)),
        _fruit("peach", (0.059, 0.059, 0.057), 0.033, (0.95, 0.65, 0.45, 1.0)),
        _fruit("plum", (0.052, 0.052, 0.050), 0.025, (0.45, 0.10, 0.35, 1.0)),
        _fruit("strawberry", (0.044, 0.044, 0.055), 0.018, (0.85, 0.10, 0.15, 1.0)),
        _fruit("pear", (0.066, 0.066, 0.100), 0.049, (0.70, 0.80, 0.25, 1.0)),
        _banana(),
        _ball("tennis_ball", 0.065, 0.058, (0.80, 0.95, 0.20, 1.0)),
        _ball("baseball", 0.075, 0.148, (0.95, 0.95, 0.90, 1.0)),
        _ball("racquetball", 0.055, 0.041, (0.15, 0.30, 0.85, 1.0)),
        _ball("golf_ball", 0.043, 0.046, (0.97, 0.97, 0.97, 1.0)),
        _mug(),
        _bowl(),
    ]


def urdf_kinds(root: str | Path) -> list[UrdfKind]:
    """Every subfolder of ``root`` that holds a ``*.urdf`` becomes a kind named after the folder.

    Raises :class:`ObjectSetError` when ``root`` is not a folder or none of its subfolders holds a URDF.
    """
    folder = Path(root).expanduser()
    if not folder.is_dir():
        raise ObjectSetError(f"objects.root={root} is not a folder; give a folder of subfolders holding *.urdf")
    kinds = []
    for sub in sorted(path for path in folder.iterdir() if path.is_dir()):
        urdfs = sorted(sub.glob("*.urdf"))
        if urdfs:
            kinds.append(UrdfKind(sub.name, urdfs[0]))
    if not kinds:
        raise ObjectSetError(f"objects.root={root} has no subfolder holding a *.urdf (expected ROOT/NAME/NAME.urdf)")
    return kinds


def make_object_set(source: str, root: str | None = None) -> ObjectSet:
    """The object set that ``objects.source`` names (``builtin`` or ``urdf_dir`` with ``root``), every kind a
    possible target (``mssearch.sim.factory.object_set_for`` narrows the built-in set's targets by geometry)."""
    if source == "builtin":
        return ObjectSet(builtin_kinds())
    if source == "urdf_dir":
        if not root:
            raise ObjectSetError("objects=urdf_dir needs objects.root=PATH")
        return ObjectSet(list(urdf_kinds(root)))
    raise ObjectSetError(f"objects.source={source} is not a source; valid: builtin, urdf_dir")


def check_loadable(object_set: ObjectSet, physics: Physics, scale: float = 1.0) -> bool:
    """Load every URDF kind of ``object_set`` once into ``physics`` (below the table) and remove it again, so that
    a model that does not load raises :class:`ObjectSetError` naming its file now; returns whether it loaded any."""
    urdfs = [kind for kind in object_set.kinds if isinstance(kind, UrdfKind)]
    for kind in urdfs:
        physics.p.removeBody(kind.spawn(physics, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0, 1.0), scale))
    return bool(urdfs)

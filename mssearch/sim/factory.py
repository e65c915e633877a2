"""Build the world a config describes (one per worker process): the one place where the root config is unpacked
into the world's own sections."""

from __future__ import annotations

from mssearch.config import Config, ObjectSource
from mssearch.sim.graspability import fits_open_hand
from mssearch.sim.gripper import FIT_MARGIN, PAD_GAP_OPEN
from mssearch.sim.objects import ObjectKind, ObjectSet, make_object_set
from mssearch.sim.world import World


def object_set_for(cfg: Config) -> ObjectSet:
    """The object set of ``cfg.objects`` (raises ``ObjectSetError`` with one line for a bad folder or target name).

    Targets, unless ``objects.targets`` names them: the built-in kinds that some resting pose lets the open hand
    straddle (``mssearch.sim.graspability``: at most the pads' open gap less ``FIT_MARGIN`` wide, within
    ``grasp.max_depth`` of the top), every kind of a URDF folder."""
    object_set = make_object_set(ObjectSource(cfg.objects.source).value, cfg.objects.root)
    if cfg.objects.get("targets") is None and all(isinstance(kind, ObjectKind) for kind in object_set.kinds):
        width, depth = PAD_GAP_OPEN - FIT_MARGIN, cfg.grasp.max_depth
        fitting = frozenset(kind.name for kind in object_set.kinds if fits_open_hand(kind, width, depth))
        return ObjectSet(object_set.kinds, fitting)
    return object_set.with_targets(cfg.objects.get("targets"))


def make_world(cfg: Config, object_set: ObjectSet | None = None) -> World:
    """A :class:`World` for ``cfg.sim`` filled from ``cfg.objects``; URDF models are test-loaded up front."""
    object_set = object_set if object_set is not None else object_set_for(cfg)
    world = World(cfg.sim, object_set, object_scale=cfg.objects.scale, object_mass=cfg.objects.mass)
    world.check_objects()
    return world

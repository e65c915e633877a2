"""Build the world a config describes (one per worker process)."""

from __future__ import annotations

from typing import Any

from mssearch.config import ObjectSource
from mssearch.sim.objects import ObjectSet, make_object_set
from mssearch.sim.world import World


def object_set_for(cfg: Any) -> ObjectSet:
    """The object set of ``cfg.objects`` (raises ``ObjectSetError`` with one line for a bad folder or target name)."""
    object_set = make_object_set(ObjectSource(cfg.objects.source).value, cfg.objects.root)
    return object_set.with_targets(cfg.objects.get("targets"))


def make_world(cfg: Any, object_set: ObjectSet | None = None) -> World:
    """A :class:`World` for ``cfg.sim`` filled from ``cfg.objects``; URDF models are test-loaded up front."""
    object_set = object_set if object_set is not None else object_set_for(cfg)
    world = World(cfg.sim, object_set, object_scale=cfg.objects.scale, object_mass=cfg.objects.mass)
    world.check_objects()
    return world

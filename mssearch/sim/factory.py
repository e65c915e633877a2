"""Build the world an experiment's :class:`~mssearch.spec.WorldSpec` describes (one per worker process)."""

from __future__ import annotations

from mssearch.config import ObjectSource
from mssearch.sim.graspability import fits_open_hand
from mssearch.sim.gripper import FIT_MARGIN, PAD_GAP_OPEN
from mssearch.sim.objects import ObjectKind, ObjectSet, make_object_set
from mssearch.sim.world import World
from mssearch.spec import WorldSpec


def object_set_for(world: WorldSpec) -> ObjectSet:
    """The object set of ``world.objects`` (raises ``ObjectSetError`` with one line for a bad folder or target
    name).

    Targets, unless ``objects.targets`` names them: the built-in kinds that some resting pose lets the open hand
    straddle (``mssearch.sim.graspability``: at most the pads' open gap less ``FIT_MARGIN`` wide, within
    ``world.target_depth``, the deepest grasp, of the top), every kind of a URDF folder."""
    objects = world.objects
    object_set = make_object_set(ObjectSource(objects.source).value, objects.root)
    if objects.targets is None and all(isinstance(kind, ObjectKind) for kind in object_set.kinds):
        width, depth = PAD_GAP_OPEN - FIT_MARGIN, world.target_depth
        fitting = frozenset(kind.name for kind in object_set.kinds if fits_open_hand(kind, width, depth))
        return ObjectSet(object_set.kinds, fitting)
    return object_set.with_targets(objects.targets)


def make_world(world: WorldSpec, object_set: ObjectSet | None = None) -> World:
    """A :class:`World` of ``world.cell`` filled from ``world.objects``; URDF models are test-loaded up front."""
    object_set = object_set if object_set is not None else object_set_for(world)
    built = World(world.cell, object_set, object_scale=world.objects.scale, object_mass=world.objects.mass)
    built.check_objects()
    return built

"""The setups of paper Table IV as compositions, and the one registry of the plug-ins they compose.

A setup's config (``conf/setup/N.yaml``) names a component for each of three slots: ``setup.grasp``,
``setup.push`` and ``setup.asp``. :data:`REGISTRY` holds, for each component, everything the rest of the project
needs to know about it: its config section, its checkpoint (the shipped file used when none is given, the loader
that checks a file is of its kind, the command that trains one), how it is built, the settings outside the world's
sections that change an episode (for ``provenance.comparable_config``), and, for an action selection, how the
policy around it is assembled. :func:`make_policy`, :func:`check_checkpoints`, :func:`checkpoint_paths` and
:func:`episode_settings` all read it. Adding a grasp policy is one entry here, its config section and its value of
``setup.grasp``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mssearch.config import Config, ConfigError
from mssearch.policies.fsp import FreeSpacePushPolicy
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.policies.hierarchy import (
    ActionSelection,
    GraspPolicy,
    HeuristicAsp,
    HierarchicalPolicy,
    PairSelectionPolicy,
    PushPolicy,
    RepeatGuard,
)
from mssearch.policies.learned import checkpoints
from mssearch.policies.learned.asp import LearnedAsp, load_asp_policy
from mssearch.policies.learned.grasp import LearnedGraspPolicy, load_grasp_policy
from mssearch.policies.learned.push import LearnedPushPolicy, load_push_policy
from mssearch.policies.learned.selection import LearnedSelection, load_selection_policy

SLOTS = ("grasp", "push", "asp")  # the fields of SetupConfig that choose a component


def component_name(value: object) -> str:
    """A setup's component name, from its enum or its plain string (configs rebuilt in worker processes)."""
    return str(getattr(value, "value", value))


def _hierarchy(cfg: Config, grasp: GraspPolicy, push: PushPolicy, asp: ActionSelection) -> HierarchicalPolicy:
    """The paper's hierarchy: the ranking, then the ASP on one object at a time (§III)."""
    return HierarchicalPolicy(grasp_policy=grasp, push_policy=push, asp=asp, repeat_guard=RepeatGuard())


def _pair_selection(cfg: Config, grasp: GraspPolicy, push: PushPolicy, scorer: Any) -> PairSelectionPolicy:
    """Setup 5: one learned choice of (object, action) over every visible object."""
    return PairSelectionPolicy(
        grasp_policy=grasp,
        push_policy=push,
        scorer=scorer,
        repeat_guard=RepeatGuard(),
        grasp_threshold=selection_grasp_threshold(cfg),
    )


@dataclass(frozen=True)
class Component:
    """One plug-in: ``slot`` and ``name`` are the setup's ``setup.<slot>=<name>`` that choose it; ``section`` its
    config section; ``shipped`` the packaged checkpoint used when ``<section>.checkpoint`` is null (None: it takes
    no checkpoint), ``load`` the function that checks a file is of its kind, ``trainer`` the command that writes
    one; ``build(cfg, checkpoint path or None)`` makes it; ``settings(cfg)`` are the settings beyond the world's
    sections that change its episodes; an action selection's ``assemble`` composes the policy around it."""

    slot: str
    name: str
    section: str
    build: Callable[[Config, str | None], Any]
    description: str = ""
    shipped: str | None = None
    load: Callable[[str], Any] | None = None
    trainer: str = ""
    settings: Callable[[Config], dict[str, Any]] = field(default=lambda cfg: {})
    assemble: Callable[[Config, GraspPolicy, PushPolicy, Any], Any] = _hierarchy

    @property
    def checkpoint_key(self) -> str:
        return f"{self.section}.checkpoint"

    def checkpoint(self, cfg: Config) -> str | None:
        """The checkpoint this component runs with: the given one, else the shipped one; None for a component
        that takes none; a one-line ConfigError where neither exists."""
        if self.shipped is None:
            return None
        path = checkpoints.resolve(getattr(cfg, self.section).checkpoint, self.shipped)
        if path is None:
            raise ConfigError(
                f"setup={cfg.setup.id} (setup.{self.slot}={self.name}) uses {self.description}: give "
                f"{self.checkpoint_key}=PATH (a {self.shipped} written by '{self.trainer}'; this installation "
                "ships none)"
            )
        return path

    def make(self, cfg: Config) -> Any:
        return self.build(cfg, self.checkpoint(cfg))


# The heuristic ASP's grasp threshold where ``asp.grasp_threshold`` is null, per grasp policy (AspConfig says why).
GRASP_THRESHOLDS = {"analytic": 0.0, "learned": 0.5}


def _or_grasp_policys_own(given: float | None, cfg: Config) -> float:
    return float(given) if given is not None else GRASP_THRESHOLDS[component_name(cfg.setup.grasp)]


def grasp_threshold(cfg: Config) -> float:
    """``asp.grasp_threshold``, or the setup's grasp policy's own where it is null."""
    return _or_grasp_policys_own(cfg.asp.grasp_threshold, cfg)


def selection_grasp_threshold(cfg: Config) -> float:
    """``selection.grasp_threshold``, or the setup's grasp policy's own where it is null."""
    return _or_grasp_policys_own(cfg.selection.grasp_threshold, cfg)


def heuristic_asp(cfg: Config) -> HeuristicAsp:
    """Mechanical Search's ASP at the config's thresholds."""
    return HeuristicAsp(grasp_threshold(cfg), cfg.asp.push_threshold)


REGISTRY: dict[tuple[str, str], Component] = {
    (entry.slot, entry.name): entry
    for entry in (
        Component("grasp", "analytic", "grasp", lambda cfg, _: AntipodalGraspPlanner(cfg.grasp)),
        Component(
            "grasp",
            "learned",
            "learned_grasp",
            lambda cfg, path: LearnedGraspPolicy(path, cfg.grasp, cfg.learned_grasp.samples, cfg.learned_grasp.planned),
            description="the learned grasp",
            shipped=checkpoints.GRASP_FILE,
            load=load_grasp_policy,
            trainer="mssearch train grasp",
            settings=lambda cfg: {
                "learned_grasp.samples": int(cfg.learned_grasp.samples),
                "learned_grasp.planned": int(cfg.learned_grasp.planned),
            },
        ),
        Component("push", "fsp", "fsp", lambda cfg, _: FreeSpacePushPolicy(cfg.fsp)),
        Component(
            "push",
            "learned",
            "push",
            lambda cfg, path: LearnedPushPolicy(path, cfg.fsp.distance, cfg.sim.transit_height),
            description="the learned push policy",
            shipped=checkpoints.PUSH_FILE,
            load=load_push_policy,
            trainer="mssearch train push",
        ),
        Component(
            "asp",
            "heuristic",
            "asp",
            lambda cfg, _: heuristic_asp(cfg),
            settings=lambda cfg: {
                "asp.grasp_threshold": grasp_threshold(cfg),
                "asp.push_threshold": float(cfg.asp.push_threshold),
            },
        ),
        Component(
            "asp",
            "learned",
            "asp",
            lambda cfg, path: LearnedAsp(path),
            description="the learned action selection policy",
            shipped=checkpoints.ASP_FILE,
            load=load_asp_policy,
            trainer="mssearch train asp",
        ),
        Component(
            "asp",
            "selection",
            "selection",
            lambda cfg, path: LearnedSelection(path),
            description="the learned selection",
            shipped=checkpoints.SELECTION_FILE,
            load=load_selection_policy,
            trainer="mssearch train selection",
            settings=lambda cfg: {"selection.grasp_threshold": selection_grasp_threshold(cfg)},
            assemble=_pair_selection,
        ),
    )
}


def components(cfg: Config) -> dict[str, Component]:
    """Slot -> the registry entry that ``cfg.setup`` names for it."""
    return {slot: REGISTRY[slot, component_name(getattr(cfg.setup, slot))] for slot in SLOTS}


def make_policy(cfg: Config, asp: ActionSelection | None = None) -> HierarchicalPolicy | PairSelectionPolicy:
    """The policy that ``cfg.setup`` names (a ConfigError, one line, for a component whose checkpoint is missing),
    assembled by its action selection's entry; ``asp`` replaces the setup's ASP inside the paper's hierarchy (the
    ASP's training env, where the agent being trained chooses)."""
    parts = components(cfg)
    grasp, push = parts["grasp"].make(cfg), parts["push"].make(cfg)
    if asp is not None:
        return _hierarchy(cfg, grasp, push, asp)
    return parts["asp"].assemble(cfg, grasp, push, parts["asp"].make(cfg))


def heuristic_policy(cfg: Config) -> HierarchicalPolicy:
    """The setup's grasp and push policies under the heuristic ranking and ASP (the selection's demonstrator)."""
    return make_policy(cfg, asp=heuristic_asp(cfg))


def episode_settings(cfg: Config) -> dict[str, Any]:
    """The setup's components and the settings of theirs, beyond the world's sections, that change an episode."""
    settings: dict[str, Any] = {"setup.id": int(cfg.setup.id)}
    for slot, component in components(cfg).items():
        settings[f"setup.{slot}"] = component.name
        settings.update(component.settings(cfg))
    return settings


def checkpoint_paths(cfg: Config) -> dict[str, str]:
    """Setting -> path of each checkpoint the setup uses (the shipped one where none is given); a learned component
    with neither is left out (:func:`check_checkpoints` says so)."""
    used = {}
    for component in components(cfg).values():
        if component.shipped is not None:
            path = checkpoints.resolve(getattr(cfg, component.section).checkpoint, component.shipped)
            if path:
                used[component.checkpoint_key] = path
    return used


def check_checkpoints(cfg: Config) -> dict[str, str]:
    """Each checkpoint the setup uses, loaded once to check that it is the right kind; a missing or wrong one is a
    one-line ConfigError. Cheap: no network is built (each worker builds its own)."""
    for component in components(cfg).values():
        path = component.checkpoint(cfg)
        if path is not None and component.load is not None:
            component.load(path)
    return checkpoint_paths(cfg)

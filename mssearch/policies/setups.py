"""The setups of paper Table IV as compositions, and the one registry of the plug-ins they compose.

A setup names a component for each of three slots, grasp, push and action selection: one config group per slot
(``conf/grasp/``, ``conf/push/``, ``conf/asp/``; each option sets ``setup.<slot>``), which ``conf/setup/N.yaml``
chooses in its defaults list and ``grasp=NAME`` (...) on the command line overrides. :data:`REGISTRY` holds, for
each component, everything the rest of the project needs to know about it: its config sections (its own first), its
checkpoint (the shipped file used when none is given, the loader that checks a file is of its kind, the command that
trains one), how it is built from its :class:`~mssearch.spec.ComponentSpec`, the keys of its sections that change an
episode (what ``config_id`` hashes, ``mssearch/eval/provenance.py``), and, for an action selection, how the policy
around it is assembled. :func:`resolve_setup` (the command line's, once per command), :func:`make_policy`,
:func:`check_checkpoints` and :func:`episode_settings` all read it. Adding a grasp policy is one entry here, its
config section, its value of ``GraspKind`` and its option ``conf/grasp/<name>.yaml``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from mssearch.config import (
    AspConfig,
    ConfigError,
    FspConfig,
    GraspConfig,
    LearnedGraspConfig,
    PushPolicyConfig,
    SelectionConfig,
    SetupConfig,
)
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
from mssearch.sim.cell import TRANSIT_HEIGHT
from mssearch.spec import SLOTS, ComponentSpec, SetupSpec, dotted

# The heuristic ASP's grasp threshold where ``asp.grasp_threshold`` is null, per grasp policy (AspConfig says why).
GRASP_THRESHOLDS = {"analytic": 0.0, "learned": 0.5}


def _hierarchy(asp_spec: ComponentSpec, grasp: GraspPolicy, push: PushPolicy, asp: ActionSelection) -> Any:
    """The paper's hierarchy: the ranking, then the ASP on one object at a time (§III)."""
    return HierarchicalPolicy(grasp_policy=grasp, push_policy=push, asp=asp, repeat_guard=RepeatGuard())


def _pair_selection(asp_spec: ComponentSpec, grasp: GraspPolicy, push: PushPolicy, scorer: Any) -> Any:
    """Setup 5: one learned choice of (object, action) over every visible object."""
    return PairSelectionPolicy(
        grasp_policy=grasp,
        push_policy=push,
        scorer=scorer,
        repeat_guard=RepeatGuard(),
        grasp_threshold=float(asp_spec.section("selection").grasp_threshold),
    )


@dataclass(frozen=True)
class Component:
    """One plug-in: ``slot`` and ``name`` are the setup's ``setup.<slot>=<name>`` that choose it; ``sections`` its
    config sections, its own first (whose ``checkpoint`` names its file); ``shipped`` the packaged checkpoint used
    when that is null (None: it takes no checkpoint), ``load`` the function that checks a file is of its kind,
    ``trainer`` the command that writes one; ``build(spec)`` makes it from its ComponentSpec; ``episode_keys`` the
    keys of its sections that change an episode (a section's name: all of its keys); an action selection's
    ``assemble`` composes the policy around it."""

    slot: str
    name: str
    sections: tuple[str, ...]
    build: Callable[[ComponentSpec], Any]
    episode_keys: tuple[str, ...] = ()
    description: str = ""
    shipped: str | None = None
    load: Callable[[str], Any] | None = None
    trainer: str = ""
    assemble: Callable[[ComponentSpec, GraspPolicy, PushPolicy, Any], Any] = _hierarchy

    @property
    def checkpoint_key(self) -> str:
        return f"{self.sections[0]}.checkpoint"

    def resolve(self, section_of: Callable[[str], Any]) -> ComponentSpec:
        """This component's spec: its sections (``section_of(name)``), its checkpoint (the given one, else the
        shipped one; None where neither exists, which :meth:`checkpoint` reports) and the file's SHA-256."""
        sections = {name: section_of(name) for name in self.sections}
        path = None
        if self.shipped is not None:
            path = checkpoints.resolve(sections[self.sections[0]].checkpoint, self.shipped)
        digest = checkpoints.sha256(path) if path is not None and Path(path).is_file() else None
        return ComponentSpec(self.slot, self.name, sections, path, digest)

    def checkpoint(self, spec: ComponentSpec, setup: int) -> str | None:
        """The checkpoint this component runs with; None for a component that takes none; a one-line ConfigError
        where neither a given nor a shipped one exists."""
        if self.shipped is None:
            return None
        if spec.checkpoint is None:
            raise ConfigError(
                f"setup={setup} (setup.{self.slot}={self.name}) uses {self.description}: give "
                f"{self.checkpoint_key}=PATH (a {self.shipped} written by '{self.trainer}'; this installation "
                "ships none)"
            )
        return spec.checkpoint

    def make(self, spec: ComponentSpec, setup: int) -> Any:
        self.checkpoint(spec, setup)
        return self.build(spec)


def heuristic_asp(settings: AspConfig) -> HeuristicAsp:
    """Mechanical Search's ASP at ``settings``' thresholds (resolved: see :func:`resolve_setup`)."""
    return HeuristicAsp(float(settings.grasp_threshold), float(settings.push_threshold))


def _learned_grasp(spec: ComponentSpec) -> LearnedGraspPolicy:
    own = spec.section("learned_grasp")
    return LearnedGraspPolicy(spec.checkpoint, spec.section("grasp"), own.samples, own.planned, own.reach)


REGISTRY: dict[tuple[str, str], Component] = {
    (entry.slot, entry.name): entry
    for entry in (
        Component(
            "grasp", "analytic", ("grasp",), lambda spec: AntipodalGraspPlanner(spec.section("grasp")), ("grasp",)
        ),
        Component(
            "grasp",
            "learned",
            ("learned_grasp", "grasp"),  # the analytic planner's grasps are among its candidates
            _learned_grasp,
            ("grasp", "learned_grasp.samples", "learned_grasp.planned", "learned_grasp.reach"),
            description="the learned grasp",
            shipped=checkpoints.GRASP_FILE,
            load=load_grasp_policy,
            trainer="mssearch train grasp",
        ),
        Component("push", "fsp", ("fsp",), lambda spec: FreeSpacePushPolicy(spec.section("fsp")), ("fsp",)),
        Component(
            "push",
            "learned",
            ("push", "fsp"),  # fsp.distance: every push's length
            lambda spec: LearnedPushPolicy(spec.checkpoint, spec.section("fsp").distance, TRANSIT_HEIGHT),
            ("fsp.distance",),
            description="the learned push policy",
            shipped=checkpoints.PUSH_FILE,
            load=load_push_policy,
            trainer="mssearch train push",
        ),
        Component(
            "asp",
            "heuristic",
            ("asp",),
            lambda spec: heuristic_asp(spec.section("asp")),
            ("asp.grasp_threshold", "asp.push_threshold"),
        ),
        Component(
            "asp",
            "learned",
            ("asp",),
            lambda spec: LearnedAsp(spec.checkpoint),
            description="the learned action selection policy",
            shipped=checkpoints.ASP_FILE,
            load=load_asp_policy,
            trainer="mssearch train asp",
        ),
        Component(
            "asp",
            "selection",
            ("selection",),
            lambda spec: LearnedSelection(spec.checkpoint),
            ("selection.grasp_threshold",),
            description="the learned selection",
            shipped=checkpoints.SELECTION_FILE,
            load=load_selection_policy,
            trainer="mssearch train selection",
            assemble=_pair_selection,
        ),
    )
}


def entry(spec: ComponentSpec) -> Component:
    """The registry entry of a component spec."""
    return REGISTRY[spec.slot, spec.name]


def _threshold(given: float | None, grasp: str) -> float:
    return float(given) if given is not None else GRASP_THRESHOLDS[grasp]


def resolve_setup(setup: SetupConfig, section_of: Callable[[str], Any]) -> SetupSpec:
    """The spec of ``setup``: for each slot its registry entry resolved (``section_of(name)`` gives a config
    section), the grasp thresholds that are null made the setup's grasp policy's own (``asp.grasp_threshold``,
    ``selection.grasp_threshold``), and the heuristic ASP's resolved settings. The command line calls it once."""
    names = {slot: str(getattr(getattr(setup, slot), "value", getattr(setup, slot))) for slot in SLOTS}
    grasp = names["grasp"]

    def resolved(name: str) -> Any:
        section = section_of(name)
        if name in ("asp", "selection"):
            return replace(section, grasp_threshold=_threshold(section.grasp_threshold, grasp))
        return section

    parts = {}
    for slot in SLOTS:
        if (slot, names[slot]) not in REGISTRY:
            valid = ", ".join(name for kind, name in REGISTRY if kind == slot)
            raise ConfigError(f"setup.{slot}={names[slot]} is not a component; valid: {valid}")
        parts[slot] = REGISTRY[slot, names[slot]].resolve(resolved)
    return SetupSpec(int(setup.id), parts["grasp"], parts["push"], parts["asp"], heuristic=resolved("asp"))


def resolve_components(slot: str, names: list[str], section_of: Callable[[str], Any], key: str) -> tuple:
    """The specs of the ``slot`` components ``names`` outside a setup (the grasps the physics oracle judges),
    each with its own sections and checkpoint; a name that is no component is a one-line ConfigError on ``key``."""
    valid = [name for kind, name in REGISTRY if kind == slot]
    for name in names:
        if name not in valid:
            raise ConfigError(f"{key}={list(names)}: {name} is not a {slot} component; valid: {', '.join(valid)}")
    return tuple(REGISTRY[slot, str(name)].resolve(section_of) for name in names)


def make_component(spec: ComponentSpec) -> Any:
    """The plug-in of ``spec`` built on its own (a one-line ConfigError where its checkpoint is missing)."""
    return entry(spec).make(spec, 0)


def own_grasp_threshold(spec: ComponentSpec) -> float:
    """The quality from which a grasp component's plan is offered, by its own scale (``GRASP_THRESHOLDS``)."""
    return GRASP_THRESHOLDS[spec.name]


# The schema of each component section (the root config's fields of these names).
SECTION_SCHEMAS = {
    "grasp": GraspConfig,
    "learned_grasp": LearnedGraspConfig,
    "fsp": FspConfig,
    "push": PushPolicyConfig,
    "asp": AspConfig,
    "selection": SelectionConfig,
}


def default_setup(setup: SetupConfig | None = None) -> SetupSpec:
    """``setup`` (default: setup 1) with every component section at its schema's defaults: what the
    Gymnasium registrations and scripts build without a composed config."""
    return resolve_setup(setup or SetupConfig(), lambda name: SECTION_SCHEMAS[name]())


def make_policy(setup: SetupSpec, asp: ActionSelection | None = None) -> HierarchicalPolicy | PairSelectionPolicy:
    """The policy of ``setup`` (a ConfigError, one line, for a component whose checkpoint is missing), assembled
    by its action selection's entry; ``asp`` replaces the setup's ASP inside the paper's hierarchy (the ASP's
    training env, where the agent being trained chooses)."""
    grasp = entry(setup.grasp).make(setup.grasp, setup.id)
    push = entry(setup.push).make(setup.push, setup.id)
    if asp is not None:
        return _hierarchy(setup.asp, grasp, push, asp)
    chosen = entry(setup.asp)
    return chosen.assemble(setup.asp, grasp, push, chosen.make(setup.asp, setup.id))


def heuristic_policy(setup: SetupSpec) -> HierarchicalPolicy:
    """The setup's grasp and push policies under the heuristic ranking and ASP (the selection's demonstrator)."""
    return make_policy(setup, asp=heuristic_asp(setup.heuristic))


def episode_settings(setup: SetupSpec) -> dict[str, Any]:
    """The setup's components, the keys of their sections that change an episode (each entry's
    ``episode_keys``) and the SHA-256 of each checkpoint they run with, as dotted keys."""
    settings: dict[str, Any] = {"setup.id": int(setup.id)}
    for spec in setup.components:
        component = entry(spec)
        settings[f"setup.{spec.slot}"] = spec.name
        flat = dotted({name: asdict(section) for name, section in spec.sections.items()})
        for key in component.episode_keys:
            settings.update(
                {found: value for found, value in flat.items() if found == key or found.startswith(f"{key}.")}
            )
        if spec.sha256 is not None:
            settings[f"{component.checkpoint_key}.sha256"] = spec.sha256
    return settings


def checkpoint_paths(setup: SetupSpec) -> dict[str, str]:
    """Setting -> path of each checkpoint the setup uses (the shipped one where none is given); a learned component
    with neither is left out (:func:`check_checkpoints` says so)."""
    return {entry(spec).checkpoint_key: spec.checkpoint for spec in setup.components if spec.checkpoint is not None}


def check_component(spec: ComponentSpec, setup: int = 0) -> None:
    """The component's checkpoint, loaded once to check that it is the right kind; a missing or wrong one is a
    one-line ConfigError. Cheap: no network is built."""
    component = entry(spec)
    path = component.checkpoint(spec, setup)
    if path is not None and component.load is not None:
        component.load(path)


def check_checkpoints(setup: SetupSpec) -> dict[str, str]:
    """:func:`check_component` of each component the setup uses (each worker builds its own networks)."""
    for spec in setup.components:
        check_component(spec, setup.id)
    return checkpoint_paths(setup)

"""The setups of paper Table IV as compositions: the config's ``setup`` names an ASP and a push policy, and
:func:`make_policy` builds the hierarchy from them, each component from its own config section."""

from __future__ import annotations

from collections.abc import Callable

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


def _required(given: str | None, name: str, missing: str) -> str:
    """``given``, else the shipped checkpoint ``name``; neither: the one-line ConfigError ``missing``."""
    path = checkpoints.resolve(given, name)
    if path is None:
        raise ConfigError(missing)
    return path


def _learned_push(cfg: Config) -> PushPolicy:
    path = _required(
        cfg.push.checkpoint,
        checkpoints.PUSH_FILE,
        f"setup={cfg.setup.id} uses the learned push policy: give push.checkpoint=PATH "
        "(a push_policy.pt written by 'mssearch train push'; this installation ships none)",
    )
    return LearnedPushPolicy(path, cfg.fsp.distance, cfg.sim.transit_height)


def _learned_asp(cfg: Config) -> ActionSelection:
    path = _required(
        cfg.asp.checkpoint,
        checkpoints.ASP_FILE,
        f"setup={cfg.setup.id} uses the learned action selection policy: give asp.checkpoint=PATH "
        "(an asp_policy.pt written by 'mssearch train asp'; this installation ships none)",
    )
    return LearnedAsp(path)


def _learned_grasp(cfg: Config) -> GraspPolicy:
    path = _required(
        cfg.learned_grasp.checkpoint,
        checkpoints.GRASP_FILE,
        "setup.grasp=learned needs learned_grasp.checkpoint=PATH (a grasp_policy.pt written by "
        "'mssearch train grasp'; this installation ships none)",
    )
    return LearnedGraspPolicy(path, cfg.grasp, cfg.learned_grasp.samples, cfg.learned_grasp.planned)


def _selection_path(cfg: Config) -> str:
    return _required(
        cfg.selection.checkpoint,
        checkpoints.SELECTION_FILE,
        f"setup={cfg.setup.id} uses the learned selection: give selection.checkpoint=PATH "
        "(a selection_policy.pt written by 'mssearch train selection'; this installation ships none)",
    )


GRASP_POLICIES: dict[str, Callable[[Config], GraspPolicy]] = {
    "analytic": lambda cfg: AntipodalGraspPlanner(cfg.grasp),
    "learned": _learned_grasp,
}
PUSH_POLICIES: dict[str, Callable[[Config], PushPolicy]] = {
    "fsp": lambda cfg: FreeSpacePushPolicy(cfg.fsp),
    "learned": _learned_push,
}
ACTION_SELECTIONS: dict[str, Callable[[Config], ActionSelection]] = {
    "heuristic": lambda cfg: heuristic_asp(cfg),
    "learned": _learned_asp,
}


def component_name(value: object) -> str:
    """A setup's component name, from its enum or its plain string (configs rebuilt in worker processes)."""
    return str(getattr(value, "value", value))


def make_policy(cfg: Config, asp: ActionSelection | None = None) -> HierarchicalPolicy | PairSelectionPolicy:
    """The policy that ``cfg.setup`` names (a ConfigError, one line, for a component whose checkpoint is missing):
    the hierarchy with its ASP, or for ``setup.asp=selection`` the learned selection over all objects; ``asp``
    replaces the setup's ASP (the ASP's training env, where the agent being trained chooses)."""
    grasp = GRASP_POLICIES[component_name(cfg.setup.grasp)](cfg)
    push = PUSH_POLICIES[component_name(cfg.setup.push)](cfg)
    if asp is None and component_name(cfg.setup.asp) == "selection":
        scorer = LearnedSelection(_selection_path(cfg))
        return PairSelectionPolicy(
            grasp_policy=grasp,
            push_policy=push,
            scorer=scorer,
            repeat_guard=RepeatGuard(),
            grasp_threshold=selection_grasp_threshold(cfg),
        )
    return HierarchicalPolicy(
        grasp_policy=grasp,
        push_policy=push,
        asp=asp if asp is not None else ACTION_SELECTIONS[component_name(cfg.setup.asp)](cfg),
        repeat_guard=RepeatGuard(),
    )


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


def heuristic_policy(cfg: Config) -> HierarchicalPolicy:
    """The setup's grasp and push policies under the heuristic ranking and ASP (the selection's demonstrator)."""
    return make_policy(cfg, asp=heuristic_asp(cfg))


def checkpoint_paths(cfg: Config) -> dict[str, str]:
    """Setting -> path of each checkpoint the setup uses (the shipped one where none is given); a learned component
    with neither is left out (:func:`check_checkpoints` says so)."""
    used = {}
    if component_name(cfg.setup.push) == "learned":
        used["push.checkpoint"] = checkpoints.resolve(cfg.push.checkpoint, checkpoints.PUSH_FILE)
    if component_name(cfg.setup.asp) == "learned":
        used["asp.checkpoint"] = checkpoints.resolve(cfg.asp.checkpoint, checkpoints.ASP_FILE)
    if component_name(cfg.setup.grasp) == "learned":
        used["learned_grasp.checkpoint"] = checkpoints.resolve(cfg.learned_grasp.checkpoint, checkpoints.GRASP_FILE)
    if component_name(cfg.setup.asp) == "selection":
        used["selection.checkpoint"] = checkpoints.resolve(cfg.selection.checkpoint, checkpoints.SELECTION_FILE)
    return {key: path for key, path in used.items() if path}


def check_checkpoints(cfg: Config) -> dict[str, str]:
    """:func:`checkpoint_paths`, each file loaded once to check that it is the right kind; a missing or wrong one
    is a one-line ConfigError. Cheap: no network is built (each worker builds its own)."""
    paths = checkpoint_paths(cfg)
    if component_name(cfg.setup.push) == "learned":
        if "push.checkpoint" not in paths:
            _learned_push(cfg)  # raises the ConfigError that says what to give
        load_push_policy(paths["push.checkpoint"])
    if component_name(cfg.setup.asp) == "learned":
        if "asp.checkpoint" not in paths:
            _learned_asp(cfg)
        load_asp_policy(paths["asp.checkpoint"])
    if component_name(cfg.setup.grasp) == "learned":
        if "learned_grasp.checkpoint" not in paths:
            _learned_grasp(cfg)
        load_grasp_policy(paths["learned_grasp.checkpoint"])
    if component_name(cfg.setup.asp) == "selection":
        if "selection.checkpoint" not in paths:
            _selection_path(cfg)
        load_selection_policy(paths["selection.checkpoint"])
    return paths

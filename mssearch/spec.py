"""The experiment spec: what one command runs, as frozen, picklable values.

The command line composes the Hydra config once, converts it (``OmegaConf.to_object``) and builds an
:class:`Experiment` from it (``mssearch/cli/experiment.py``); nothing below the command line sees the composed
root. An experiment holds

- the :class:`WorldSpec`: the work cell (``mssearch/sim/cell.py``, with the user's ``sim`` settings), the object
  set, perception and the deepest grasp (which kinds may be the target);
- the :class:`SetupSpec`: for each slot (grasp, push, action selection) the :class:`ComponentSpec` of the plug-in
  the setup names, with only its own config sections, its checkpoint resolved (the given file or the shipped one)
  and that file's SHA-256; and the heuristic ASP's thresholds, resolved for the setup's grasp policy (the
  demonstrator of the learned selections and the ASP env's stand-in);
- the command's own sections (``eval`` for ``mssearch eval``, ``sac`` and ``push_env`` for ``train push``, ...;
  the others are None), and an evaluation's seeds.

Workers receive the experiment (or a part of it); components are built from their own ComponentSpec; provenance
records ``dataclasses.asdict`` of it. The section types are the schemas of ``mssearch/config.py``: a spec holds
them as values and never changes them (``dataclasses.replace`` makes a changed copy).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from enum import Enum
from typing import Any

from mssearch.config import (
    AspConfig,
    AspEnvConfig,
    BenchConfig,
    DqnConfig,
    EvalConfig,
    GraspDataConfig,
    GraspTrainConfig,
    ObjectsConfig,
    PerceptionConfig,
    PushEnvConfig,
    ReportConfig,
    SacConfig,
    SelectionDataConfig,
    SelectionTrainConfig,
    TrainConfig,
)
from mssearch.sim.cell import WorkCell

SLOTS = ("grasp", "push", "asp")  # a setup's slots, each filled by one component


@dataclass(frozen=True)
class WorldSpec:
    """The work cell and what fills its heaps: ``cell`` (every physical constant, the user's ``sim`` settings
    applied), ``objects``, ``perception``, and ``target_depth``, the deepest grasp (``grasp.max_depth``), which
    decides the built-in kinds that may be the target (``mssearch/sim/factory.py``)."""

    cell: WorkCell = field(default_factory=WorkCell)
    objects: ObjectsConfig = field(default_factory=ObjectsConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    target_depth: float = 0.03

    @property
    def min_target_pixels(self) -> int:
        return int(self.perception.min_target_pixels)


@dataclass(frozen=True)
class ComponentSpec:
    """One plug-in as a setup uses it: ``slot`` and ``name`` (``setup.<slot>=<name>``), ``sections`` (its own
    config sections by name, nothing else), ``checkpoint`` (the file it runs with: the given one, else the shipped
    one; None where it takes none or none exists) and that file's ``sha256``."""

    slot: str
    name: str
    sections: Mapping[str, Any] = field(default_factory=dict)
    checkpoint: str | None = None
    sha256: str | None = None

    def section(self, name: str) -> Any:
        return self.sections[name]


@dataclass(frozen=True)
class SetupSpec:
    """A setup (paper Table IV, or setup 5): its ``id``, the component in each slot, and ``heuristic``, the
    heuristic ASP's thresholds resolved for the setup's grasp policy."""

    id: int
    grasp: ComponentSpec
    push: ComponentSpec
    asp: ComponentSpec
    heuristic: AspConfig = field(default_factory=AspConfig)

    @property
    def components(self) -> tuple[ComponentSpec, ComponentSpec, ComponentSpec]:
        return (self.grasp, self.push, self.asp)

    def section(self, name: str) -> Any:
        """The config section ``name`` of the first component that has it (the analytic planner's ``grasp`` is
        the learned grasp's too; the FSP's ``fsp`` holds every push's length)."""
        for component in self.components:
            if name in component.sections:
                return component.sections[name]
        raise KeyError(f"no component of setup {self.id} has a section {name!r}")


@dataclass(frozen=True)
class Experiment:
    """One command's experiment; see the module docstring. ``seed`` picks ``render``'s scene and seeds the rest;
    ``heap`` is the heap size of an evaluation or a render; ``seeds`` the evaluation's heaps; ``setups`` (for
    ``mssearch bench``, which measures several) every setup preset ``conf/setup/N.yaml`` on the same sections;
    ``judges`` the grasp components whose offers the physics oracle judges, by name (``eval.oracle.grasps``, then
    ``eval.oracle.networks``: the learned grasp with another checkpoint)."""

    command: str
    seed: int
    heap: int
    world: WorldSpec
    setup: SetupSpec
    seeds: tuple[int, ...] = ()
    setups: Mapping[int, SetupSpec] = field(default_factory=dict)
    judges: tuple[tuple[str, ComponentSpec], ...] = ()
    eval: EvalConfig | None = None
    report: ReportConfig | None = None
    bench: BenchConfig | None = None
    train: TrainConfig | None = None
    sac: SacConfig | None = None
    push_env: PushEnvConfig | None = None
    dqn: DqnConfig | None = None
    asp_env: AspEnvConfig | None = None
    grasp_data: GraspDataConfig | None = None
    grasp_train: GraspTrainConfig | None = None
    selection_data: SelectionDataConfig | None = None
    selection_train: SelectionTrainConfig | None = None

    def as_dict(self) -> dict[str, Any]:
        """The experiment as plain JSON-ready data (enums as their values, tuples as lists): what checkpoints and
        provenance store."""
        return plain_data(asdict(self))


def dotted(value: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts as one flat dict of dotted keys (``{"sim": {"gui": False}}`` -> ``{"sim.gui": False}``)."""
    if not isinstance(value, dict):
        return {prefix: value}
    flat: dict[str, Any] = {}
    for key, item in value.items():
        flat.update(dotted(item, f"{prefix}.{key}" if prefix else str(key)))
    return flat


def plain_data(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(key): plain_data(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_data(item) for item in value]
    if isinstance(value, Enum):
        return value.value
    return value

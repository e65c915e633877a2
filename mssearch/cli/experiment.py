"""From the composed root config to the experiment spec (``mssearch/spec.py``): the one place that reads the root.

:func:`experiment` converts the root once (``OmegaConf.to_object``: typed dataclasses, enums as enums) and builds
the frozen :class:`~mssearch.spec.Experiment`: the world, the setup's components resolved through the registry
(``mssearch/policies/setups.py``: each with only its own sections, its checkpoint and that file's hash), the
command's own sections and an evaluation's seeds. :func:`validate` checks the values that a schema's types cannot
express, and :func:`check_experiment` what needs the disk (object folders, checkpoints, training data), each
failure a :class:`ConfigError` with one line.
"""

from __future__ import annotations

import importlib.resources
from dataclasses import replace
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf, open_dict

from mssearch.config import (
    BENCH_SUITES,
    COMMAND_SECTIONS,
    SELECTION_BEHAVIOURS,
    SWEEP_LAUNCHERS,
    Config,
    ConfigError,
    ObjectSource,
    SetupConfig,
)
from mssearch.seeds import Split, split_of, split_seeds
from mssearch.sim.cell import WorkCell
from mssearch.spec import Experiment, WorldSpec, dotted


def plain(cfg: Config | DictConfig) -> Config:
    """The root as typed dataclasses (a composed ``DictConfig`` converted once, Hydra's own node left out; a
    ``Config`` as it is)."""
    if not isinstance(cfg, DictConfig):
        return cfg
    if "hydra" in cfg:
        cfg = cfg.copy()
        with open_dict(cfg):
            del cfg["hydra"]
    return OmegaConf.to_object(cfg)  # type: ignore[return-value]


def experiment(cfg: Config | DictConfig) -> Experiment:
    """The experiment spec of a composed root config (see the module docstring)."""
    from mssearch.policies.setups import resolve_setup

    root = plain(cfg)
    world = WorldSpec(
        cell=WorkCell().with_settings(root.sim),
        objects=root.objects,
        perception=root.perception,
        target_depth=float(root.grasp.max_depth),
    )
    setup = resolve_setup(root.setup, lambda name: getattr(root, name))
    own = {name: getattr(root, name) for name in COMMAND_SECTIONS.get(root.command, ())}
    setups = {}
    if root.command == "bench":
        for number in range(1, 6):
            setups[number] = resolve_setup(setup_preset(root.setup, number), lambda name: getattr(root, name))
    seeds: tuple[int, ...] = ()
    judges: tuple = ()
    if root.eval is not None and "eval" in own:
        chosen = root.eval.seeds or split_seeds(root.eval.split, root.eval.episodes)
        seeds = tuple(int(seed) for seed in chosen)
        if root.eval.oracle.candidates > 0:
            from mssearch.policies.setups import resolve_components

            names = [str(name) for name in root.eval.oracle.grasps]
            specs = resolve_components("grasp", names, lambda name: getattr(root, name), "eval.oracle.grasps")
            judges = tuple(zip(names, specs)) + network_judges(root, names)
    return Experiment(
        command=root.command,
        seed=int(root.seed),
        heap=int(root.heap),
        world=world,
        setup=setup,
        seeds=seeds,
        setups=setups,
        judges=judges,
        **own,
    )


def setup_preset(setup: SetupConfig, number: int) -> SetupConfig:
    """``setup`` with the choices of ``conf/setup/<number>.yaml`` (its id and the slots its defaults list
    overrides; a slot it leaves, like setups 1-4's grasp, keeps ``setup``'s)."""
    preset = OmegaConf.load(str(importlib.resources.files("mssearch.conf") / "setup" / f"{number}.yaml"))
    chosen: dict[str, Any] = {"id": int(preset.setup.id)}
    for item in preset.get("defaults", []):
        for key, value in item.items():  # {"override /push": "learned"}
            chosen[str(key).split("/")[-1]] = str(value)
    return replace(setup, **chosen)


def network_judges(root: Config, names: list[str]) -> tuple:
    """``eval.oracle.networks`` as judges: by name, the learned grasp (its ``learned_grasp`` section) with that
    checkpoint (``+eval.oracle.networks.NAME=PATH``: Hydra adds a key with ``+``); a name already among
    ``eval.oracle.grasps``, or a file that does not exist, is a one-line ConfigError."""
    from mssearch.policies.setups import resolve_components

    judges = []
    for name, path in root.eval.oracle.networks.items():
        if name in names:
            raise ConfigError(f"eval.oracle.networks: {name} is already judged (eval.oracle.grasps={names}); rename it")
        key = f"eval.oracle.networks.{name}"
        if not Path(path).is_file():
            raise ConfigError(f"{key}={path} does not exist; give a grasp_policy.pt written by 'mssearch train grasp'")
        section = replace(root.learned_grasp, checkpoint=str(path))
        sections = {"learned_grasp": section, "grasp": root.grasp}
        judges.append((str(name), resolve_components("grasp", ["learned"], sections.__getitem__, key)[0]))
    return tuple(judges)


def _counts(root: Config) -> dict[str, int]:
    """Every count that must not be negative, by its dotted key, of the sections this command has."""
    named = {
        "eval": ("episodes", "workers", "record", "max_actions", "oracle.candidates", "oracle.tilted"),
        "bench": ("repeats", "episodes", "sweep_episodes"),
        "sac": ("episodes", "batch_size"),
        "dqn": ("episodes", "batch_size"),
        "train": ("workers",),
        "grasp_data": ("states", "candidates", "tilted", "target_candidates", "target_best"),
        "selection_data": ("episodes",),
        "selection_train": ("updates",),
    }
    counts = {"seed": root.seed, "perception.min_target_pixels": root.perception.min_target_pixels}
    for section, keys in named.items():
        values = getattr(root, section)
        if values is not None:
            counts.update({f"{section}.{key}": _leaf(values, key) for key in keys})
    return counts


def _leaf(values: Any, key: str) -> Any:
    for part in key.split("."):
        values = getattr(values, part)
    return values


def validate(cfg: Config | DictConfig, object_count: int | None = None) -> None:
    """Check values that the schema's types cannot; raise :class:`ConfigError` with a one-line message.

    ``object_count`` is the size of the object set, when known, to check that a heap can be filled (heaps draw
    objects without replacement, paper §VI-B).
    """
    root = plain(cfg)
    if root.setup.id not in (1, 2, 3, 4, 5):
        raise ConfigError(f"setup={root.setup.id} is not a setup; valid: 1, 2, 3, 4, 5")
    if root.heap < 1:
        raise ConfigError(f"heap={root.heap} must be a positive number of objects")
    if object_count is not None and root.heap > object_count:
        raise ConfigError(
            f"heap={root.heap} needs {root.heap} distinct objects but the object set has {object_count}; "
            f"valid: 1..{object_count}"
        )
    for name, value in _counts(root).items():
        if value < 0:
            raise ConfigError(f"{name}={value} must not be negative")
    if root.eval is not None:
        bad_seeds = [seed for seed in (root.eval.seeds or []) if seed < 0]
        if bad_seeds:
            raise ConfigError(
                f"eval.seeds={list(root.eval.seeds)}: {bad_seeds[0]} is not a seed; valid: integers >= 0 (the "
                "splits: train from 0, validation from 2,000,000, test from 3,000,000)"
            )
        oracle = root.eval.oracle
        if oracle.every < 1:
            raise ConfigError(f"eval.oracle.every={oracle.every} must be at least 1 (judge every n-th decision)")
        if oracle.candidates > 0:
            seeds = root.eval.seeds or split_seeds(root.eval.split, root.eval.episodes)
            on_test = [seed for seed in seeds if split_of(int(seed)) == Split.test]
            if on_test:
                raise ConfigError(
                    f"eval.oracle.candidates={oracle.candidates} would judge test heaps (seed {on_test[0]}): the "
                    "oracle steers choices; valid: eval.split=validation, or train or validation eval.seeds"
                )
        if root.eval.threads < 1:
            raise ConfigError(f"eval.threads={root.eval.threads} must be at least 1 (torch threads per worker)")
    bench = root.bench
    if bench is not None:
        if bench.sweep_launcher not in SWEEP_LAUNCHERS:
            raise ConfigError(
                f"bench.sweep_launcher={bench.sweep_launcher} is not a launcher; valid: {', '.join(SWEEP_LAUNCHERS)}"
            )
        if bench.suite not in BENCH_SUITES:
            raise ConfigError(f"bench.suite={bench.suite} is not a suite; valid: {', '.join(BENCH_SUITES)}")
        if bench.profile_heaps < 1 or not set(bench.profile_setups) <= {1, 2, 3, 4, 5}:
            raise ConfigError(
                f"bench.profile_setups={list(bench.profile_setups)} bench.profile_heaps={bench.profile_heaps}: "
                "valid: setups among 1-5, at least one heap"
            )
    data = root.selection_data
    if data is not None:
        if data.behaviour not in SELECTION_BEHAVIOURS:
            raise ConfigError(
                f"selection_data.behaviour={data.behaviour} is not a behaviour; "
                f"valid: {', '.join(SELECTION_BEHAVIOURS)}"
            )
        if not 0.0 <= data.epsilon <= 1.0:
            raise ConfigError(f"selection_data.epsilon={data.epsilon} is not a probability; valid: 0..1")
    if root.selection_train is not None and root.selection_train.n_step < 1:
        raise ConfigError(f"selection_train.n_step={root.selection_train.n_step} must be at least 1")
    if root.objects.source == ObjectSource.urdf_dir and not root.objects.root:
        raise ConfigError("objects=urdf_dir needs objects.root=PATH, a folder of subfolders holding *.urdf")
    camera = root.sim.camera
    if camera.width < 16 or camera.height < 16:
        raise ConfigError(f"sim.camera.width/height={camera.width}x{camera.height} is too small; valid: >= 16")
    if root.sim.time_step <= 0 or root.sim.time_step > 1.0 / 100.0:
        raise ConfigError(f"sim.time_step={root.sim.time_step} is outside (0, 0.01]; 1/240 is the default")
    if root.objects.scale <= 0:
        raise ConfigError(f"objects.scale={root.objects.scale} must be positive")


def check_experiment(cfg: Config | DictConfig) -> Experiment:
    """Value checks, the object set (a folder without URDFs fails here), the checkpoints of an evaluation and the
    folders of training data; returns the experiment spec. Raises ConfigError."""
    from mssearch.sim.factory import object_set_for
    from mssearch.sim.objects import ObjectKind

    if isinstance(cfg, DictConfig) and cfg.objects.source == ObjectSource.urdf_dir:
        if OmegaConf.is_missing(cfg.objects, "root"):
            raise ConfigError("objects=urdf_dir needs objects.root=PATH, a folder of subfolders holding *.urdf")
    root = plain(cfg)
    spec = experiment(root)
    object_set = object_set_for(spec.world)
    validate(root, object_count=len(object_set))
    if spec.command != "report" and not all(isinstance(kind, ObjectKind) for kind in object_set.kinds):
        # Every other command builds worlds: a URDF of the folder that does not load fails now, in one line.
        from mssearch.sim.client import Physics
        from mssearch.sim.objects import check_loadable

        physics = Physics(gui=False, time_step=spec.world.cell.time_step)
        try:
            check_loadable(object_set, physics, spec.world.objects.scale)
        finally:
            physics.close()
    if spec.command == "eval":
        from mssearch.policies.setups import check_checkpoints, check_component

        check_checkpoints(spec.setup)  # loads each file once, builds no network
        for _, judge in spec.judges:
            check_component(judge)
    if spec.command.startswith("train_"):
        _check_training_data(spec)
    if spec.report is not None:
        from mssearch.eval.merged import collect

        collect(list(spec.report.paths))
    return spec


def _check_training_data(spec: Experiment) -> None:
    """Every folder named as training data holds data of its kind (a path holding nothing is not an empty fit)."""
    from mssearch.eval.observations import PREFIX
    from mssearch.io import require_data

    episodes = f"{PREFIX}*.npz"
    if spec.grasp_train is not None:
        from mssearch.rl.grasp.labels import MANIFEST, PACKED

        require_data("grasp_train.data", spec.grasp_train.data, (MANIFEST, f"*{PACKED}"), "grasp label shards")
    if spec.selection_train is not None:
        require_data("selection_train.data", spec.selection_train.data, episodes, "stored episodes")
    if spec.dqn is not None:
        require_data("dqn.demonstrations", spec.dqn.demonstrations, episodes, "stored episodes")


def user_leaves(cfg: Any) -> list[str]:
    """The dotted keys a user can override in a composed config (Hydra's own node aside)."""
    plain = OmegaConf.to_container(cfg, resolve=False) if isinstance(cfg, DictConfig) else cfg
    sections = {key: node for key, node in plain.items() if node is not None}  # None: another command's section
    return sorted(key for key in dotted(sections) if not key.startswith("hydra.") and key != "command")

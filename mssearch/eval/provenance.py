"""What produced a folder of episode records: ``provenance.json`` beside ``episodes.jsonl``.

It holds the git commit and package version, the object set, the hashes of the checkpoints the setup uses, the
whole experiment spec (``experiment``: ``dataclasses.asdict`` of it) and the *comparable configuration*: the
settings that change an episode, flattened to dotted keys. Those are the work cell (``sim.*``, every physical
constant of ``mssearch/sim/cell.py`` with the user's settings, the GUI aside), the object set by content (its
kinds' and targets' names hashed, not the folder's path, so that the same objects on two machines compare equal),
its scale and mass, perception, the keys of each of the setup's components that its registry entry names
(``episode_keys`` in ``mssearch/policies/setups.py``: the learned push's ``fsp.distance`` but no other FSP key)
with the SHA-256 of each checkpoint, the heap size and the action budget. Its hash, ``config_id``, is stamped on
every record, so that records of differing configurations are never mixed silently: the evaluator refuses to
resume into a folder of another configuration, and ``mssearch report`` keeps differing configurations apart and
says which settings differ. A refactor that changes no episode keeps it. The git commit is stamped on every
record as well: a resumed run rewrites ``provenance.json`` with its own commit. ``platform`` names the machine
(CPU model, thread count, versions of Python, torch, numpy and pybullet): records are meant to be the same on any
machine, and this is what to compare when two are not.

Settings that do not change an episode are left out: how many episodes and workers, progress bars, videos,
training and benchmark settings. ``setup`` and ``heap`` are part of the comparable config but are what a sweep
varies, so :func:`differing_keys` ignores them when it compares runs.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from dataclasses import asdict
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from mssearch.io import atomic_write_text
from mssearch.policies.setups import entry, episode_settings
from mssearch.sim.factory import object_set_for
from mssearch.sim.objects import ObjectSet
from mssearch.spec import Experiment, dotted, plain_data

PROVENANCE = "provenance.json"
SWEPT = ("setup.id", "setup.asp", "setup.push", "heap")
DIRTY = "-dirty-"  # between a commit and the hash of the uncommitted diff it ran with (git_commit)


def _names_hash(names: list[str]) -> str:
    return hashlib.sha256("\n".join(sorted(names)).encode()).hexdigest()[:12]


def object_identity(object_set: ObjectSet) -> dict[str, Any]:
    """The object set by content: how many kinds and targets, and their names hashed."""
    names = sorted(kind.name for kind in object_set.kinds)
    targets = sorted(object_set.targets) if object_set.targets is not None else names
    return {
        "count": len(names),
        "names_sha256": _names_hash(names),
        "targets": len(targets),
        "targets_sha256": _names_hash(targets),
    }


def comparable_config(spec: Experiment, object_set: ObjectSet | None = None) -> dict[str, Any]:
    """The settings that change an episode, as dotted keys (see the module docstring)."""
    world = spec.world
    flat = dotted(plain_data(asdict(world.cell)), "sim")
    flat.pop("sim.gui", None)  # a window does not change the physics
    objects = world.objects
    identity = object_identity(object_set if object_set is not None else object_set_for(world))
    flat["objects.source"] = str(getattr(objects.source, "value", objects.source))
    flat["objects.scale"] = float(objects.scale)
    flat["objects.mass"] = objects.mass
    flat.update({f"objects.{key}": value for key, value in identity.items()})
    flat.update(dotted(asdict(world.perception), "perception"))
    flat.update(plain_data(episode_settings(spec.setup)))  # the setup's components and their keys (setups.REGISTRY)
    flat["heap"] = int(spec.heap)
    flat["eval.max_actions"] = int(spec.eval.max_actions)
    return dict(sorted(flat.items()))


def config_id(comparable: dict[str, Any]) -> str:
    """A short hash of a comparable config."""
    return hashlib.sha256(json.dumps(comparable, sort_keys=True, default=str).encode()).hexdigest()[:12]


def git_commit() -> str:
    """The commit of the mssearch source tree, or ``unknown``. A tree with uncommitted changes to tracked files gives
    ``<commit>-dirty-<hash>``, the hash the first 12 hex digits of the SHA-256 of ``git diff HEAD``: no commit
    reproduces such records, and two runs of different changes are told apart (``mssearch report`` marks them)."""
    root = Path(__file__).resolve().parents[2]
    if not (root / "pyproject.toml").is_file():  # an installed copy: a git repo around it says nothing about it
        return "unknown"
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        diff = (
            subprocess.run(
                ["git", "-C", str(root), "diff", "HEAD", "--binary"], capture_output=True, timeout=30, check=True
            ).stdout
            if dirty
            else b""
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if not commit:
        return "unknown"
    return f"{commit}{DIRTY}{hashlib.sha256(diff).hexdigest()[:12]}" if dirty else commit


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), else what :mod:`platform` knows."""
    import platform

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine(threads: int) -> dict[str, Any]:
    """The platform an evaluation ran on (see the module docstring)."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    import numpy
    import torch

    try:
        pybullet = version("pybullet")
    except PackageNotFoundError:
        pybullet = "unknown"
    return {
        "cpu": cpu_model(),
        "machine": platform.machine(),
        "system": platform.system(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": numpy.__version__,
        "pybullet": pybullet,
        "torch_threads": int(threads),
    }


def provenance(spec: Experiment) -> dict[str, Any]:
    """The provenance record of an evaluation of ``spec``."""
    from importlib.metadata import PackageNotFoundError, version

    object_set = object_set_for(spec.world)
    comparable = comparable_config(spec, object_set)
    try:
        package = version("mssearch")
    except PackageNotFoundError:
        package = "unknown"
    setup = spec.setup
    return {
        "config_id": config_id(comparable),
        "git_commit": git_commit(),
        "mssearch_version": package,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "platform": machine(spec.eval.threads),
        "object_set": {
            "source": comparable["objects.source"],
            "root": spec.world.objects.root,
            **object_identity(object_set),
        },
        "checkpoints": {
            entry(component).checkpoint_key: {"path": component.checkpoint, "sha256": component.sha256}
            for component in setup.components
            if component.checkpoint is not None
        },
        "config": comparable,
        "experiment": spec.as_dict(),
    }


def read_provenance(folder: Path) -> dict[str, Any] | None:
    path = Path(folder) / PROVENANCE
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError:
        return None


def write_provenance(folder: Path, record: dict[str, Any]) -> None:
    atomic_write_text(Path(folder) / PROVENANCE, json.dumps(record, indent=2, default=str) + "\n")


def differing_keys(configs: list[dict[str, Any]], ignore: tuple[str, ...] = SWEPT) -> list[str]:
    """The dotted keys whose values differ between the configs that have them.

    A key that only some setups have (the heuristic ASP's thresholds, a learned policy's checkpoint hash) is
    compared among those setups only: its absence elsewhere is the setup, not a difference.
    """
    keys = sorted({key for config in configs for key in config} - set(ignore))
    return [key for key in keys if len({json.dumps(c[key], default=str) for c in configs if key in c}) > 1]

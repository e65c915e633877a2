"""What produced a folder of episode records: ``provenance.json`` beside ``episodes.jsonl``.

It holds the git commit and package version, the object set, the hashes of the checkpoints the setup uses, and
the *comparable configuration*: every setting that changes an episode (simulation, objects, perception, the
planners, the setup's policies, the action budget), flattened to dotted keys, with checkpoints replaced by
their SHA-256. Its hash, ``config_id``, is stamped on every record, so that records of differing configurations
are never mixed silently: the evaluator refuses to resume into a folder of another configuration, and
``mssearch report`` keeps differing configurations apart and says which settings differ. The git commit is
stamped on every record as well: a resumed run rewrites ``provenance.json`` with its own commit. ``platform``
names the machine (CPU model, thread count, versions of Python, torch, numpy and pybullet): records are meant to
be the same on any machine, and this is what to compare when two are not.

Settings that do not change an episode are left out: how many episodes and workers, progress bars, videos,
training and benchmark settings. ``setup`` and ``heap`` are part of the comparable config but are what a sweep
varies, so :func:`differing_keys` ignores them when it compares runs.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from mssearch.config import Config
from mssearch.io import atomic_write_text
from mssearch.policies.learned import checkpoints as shipped
from mssearch.policies.setups import checkpoint_paths, episode_settings
from mssearch.sim.factory import object_set_for

PROVENANCE = "provenance.json"
EPISODE_SECTIONS = ("sim", "objects", "perception", "grasp", "fsp")
SWEPT = ("setup.id", "setup.asp", "setup.push", "heap")
DIRTY = "-dirty-"  # between a commit and the hash of the uncommitted diff it ran with (git_commit)


def _flatten(prefix: str, value: Any, into: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for key, item in value.items():
            _flatten(f"{prefix}.{key}" if prefix else str(key), item, into)
    else:
        into[prefix] = value


def comparable_config(cfg: Config) -> dict[str, Any]:
    """The settings that change an episode, as dotted keys (see the module docstring)."""
    plain = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    flat: dict[str, Any] = {}
    for section in EPISODE_SECTIONS:
        _flatten(section, plain.get(section, {}), flat)
    flat.pop("sim.gui", None)  # a window does not change the physics
    flat.update(episode_settings(cfg))  # the setup's components and their own settings (setups.REGISTRY)
    flat["heap"] = int(cfg.heap)
    flat["eval.max_actions"] = int(cfg.eval.max_actions)
    for key, path in checkpoint_paths(cfg).items():
        flat[f"{key}.sha256"] = shipped.sha256(path)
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


def provenance(cfg: Config) -> dict[str, Any]:
    """The provenance record of an evaluation of ``cfg``."""
    from importlib.metadata import PackageNotFoundError, version

    comparable = comparable_config(cfg)
    try:
        package = version("mssearch")
    except PackageNotFoundError:
        package = "unknown"
    object_set = object_set_for(cfg)
    names = sorted(kind.name for kind in object_set.kinds)
    targets = sorted(object_set.targets) if object_set.targets is not None else names
    return {
        "config_id": config_id(comparable),
        "git_commit": git_commit(),
        "mssearch_version": package,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "platform": machine(cfg.eval.threads),
        "object_set": {
            "source": comparable["objects.source"],
            "root": comparable.get("objects.root"),
            "count": len(names),
            "names_sha256": hashlib.sha256("\n".join(names).encode()).hexdigest()[:12],
            "targets": len(targets),
            "targets_sha256": hashlib.sha256("\n".join(targets).encode()).hexdigest()[:12],
        },
        "checkpoints": {
            key: {"path": path, "sha256": shipped.sha256(path)} for key, path in checkpoint_paths(cfg).items()
        },
        "config": comparable,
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

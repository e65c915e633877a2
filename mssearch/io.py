"""Output folders and atomic writes (a killed run never leaves a half-written record or checkpoint)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mssearch.config import ConfigError


def output_dir() -> Path:
    """The Hydra run (or sweep job) dir when running under Hydra, else ``outputs/`` in the working dir."""
    from hydra.core.hydra_config import HydraConfig

    if HydraConfig.initialized():
        folder = Path(HydraConfig.get().runtime.output_dir)
    else:
        folder = Path("outputs")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and an atomic rename (the folder is
    made if missing: a result computed for an hour is not lost to a path like ``bench.output=sub/x.json``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(temporary, 0o666 & ~umask)  # mkstemp's 0600 would keep a report from the other users of a machine
    try:
        with os.fdopen(handle, "w") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def save_figure(figure: Any, path: Path, dpi: int = 120) -> Path:
    """A matplotlib figure laid out, written as PNG through a temporary file and an atomic rename, and closed."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.tmp")
    try:
        figure.tight_layout()
        figure.savefig(temporary, dpi=dpi, format="png")
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
        plt.close(figure)
    return path


def atomic_savez(path: Path, **arrays: object) -> None:
    """``numpy.savez_compressed`` into a temporary file beside ``path``, then an atomic rename (a reader never sees
    half a file)."""
    import numpy as np

    path = Path(path)
    temporary = path.parent / f".{path.name}.tmp.npz"
    np.savez_compressed(temporary, **arrays)
    os.replace(temporary, path)


def require_data(setting: str, folders: Sequence[str], pattern: str | tuple[str, ...], what: str) -> None:
    """Each folder a user named as training data exists and holds a file matching ``pattern`` (or one of them)
    below it: a path that holds nothing is a one-line :class:`ConfigError`, not a fit on nothing."""
    patterns = (pattern,) if isinstance(pattern, str) else pattern
    for folder in folders:
        path = Path(folder)
        if not path.exists():
            raise ConfigError(f"{setting}: {folder} does not exist; valid: folders holding {what}")
        if not path.is_dir() or not any(next(path.rglob(each), None) for each in patterns):
            raise ConfigError(f"{setting}: {folder} holds no {what} ({' or '.join(patterns)} below it)")


def writable_folder(path: Path) -> str | None:
    """Why ``path`` cannot be made into a folder that a run writes to (its nearest existing parent is not a folder,
    or a folder cannot be created in it), or None where it can. Creates and removes one empty folder to find out."""
    probe = Path(path).absolute()
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        return f"{probe} is not a folder"
    try:
        tempfile.TemporaryDirectory(dir=probe, prefix=".mssearch-probe-").cleanup()
    except OSError as error:
        return f"no folder can be made in {probe} ({error.strerror or error})"
    return None

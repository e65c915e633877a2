"""Output folders and atomic writes (a killed run never leaves a half-written record or checkpoint)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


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


def atomic_savez(path: Path, **arrays: object) -> None:
    """``numpy.savez_compressed`` into a temporary file beside ``path``, then an atomic rename (a reader never sees
    half a file)."""
    import numpy as np

    path = Path(path)
    temporary = path.parent / f".{path.name}.tmp.npz"
    np.savez_compressed(temporary, **arrays)
    os.replace(temporary, path)

"""Training files: atomic checkpoint saves and the replay buffers beside them."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import torch

from mssearch.config import ConfigError
from mssearch.policies.learned.checkpoints import load_file


def save_atomic(payload: dict, path: Path) -> None:
    """``torch.save`` into a temporary file beside ``path``, then an atomic rename."""
    temporary = path.with_name(f".{path.name}.tmp")
    torch.save(payload, temporary)
    os.replace(temporary, path)


REPLAY = "replay"


def save_replay(buffer: Any, folder: Path, frames: int) -> dict | None:
    """Save a TorchRL replay buffer with its own ``dumps`` (storage, sampler, writer, transforms) into
    ``folder/replay_<frames>``, written under a temporary name and renamed when complete. Returns the entry a
    checkpoint names it by (``folder``, ``size``), or None for an empty buffer. Written before the checkpoint and
    pruned after it (:func:`prune_replays`), so the replay a checkpoint names exists whenever it is killed. The
    storage is written at its full capacity (``train.buffer_size``), as TorchRL memory-maps it."""
    if len(buffer) == 0:
        return None
    name = f"{REPLAY}_{frames}"
    target, fresh = folder / name, folder / f".{name}.tmp"
    if not target.is_dir():  # the same step count is the same transitions: written already
        shutil.rmtree(fresh, ignore_errors=True)
        buffer.dumps(fresh)
        os.replace(fresh, target)
    return {"folder": name, "size": len(buffer)}


def prune_replays(folder: Path, keep: dict | None) -> None:
    """Remove every saved replay in ``folder`` but the one ``keep`` names (after its checkpoint was written)."""
    for path in folder.glob(f"{REPLAY}_*"):
        if keep is None or path.name != keep["folder"]:
            shutil.rmtree(path, ignore_errors=True)


def save_checkpoint(path: Path, kind: str, buffer: Any, state: dict, config: dict, **weights: Any) -> None:
    """A trainer's checkpoint protocol: the replay buffer first (``replay_<frames>/``), then the checkpoint at
    ``path`` that names it (``kind``, the ``weights``, the counters ``state`` and the run's ``config``; atomically),
    then the older replays go. A kill at any point leaves a checkpoint whose replay exists, and a resumed run
    continues with the transitions it had."""
    replay = save_replay(buffer, path.parent, state["frames"])
    save_atomic({"kind": kind, "replay": replay, **weights, "counters": dict(state), "config": config}, path)
    prune_replays(path.parent, replay)


def load_replay(buffer: Any, checkpoint: str | Path, entry: dict | None) -> int:
    """Fill ``buffer`` with the replay that ``checkpoint`` names (its ``replay`` entry, :func:`save_replay`).
    Returns how many transitions it holds now; a checkpoint that names none (its buffer was empty, or an older
    version wrote it) resumes with an empty buffer. A missing or changed replay is a one-line ConfigError."""
    if not entry:
        return 0
    folder = Path(checkpoint).expanduser().parent / entry["folder"]
    if not folder.is_dir():
        raise ConfigError(f"train.resume={checkpoint}: its replay buffer {folder} is missing; resume from a run folder")
    buffer.loads(folder)
    if len(buffer) != entry["size"]:
        raise ConfigError(
            f"train.resume={checkpoint}: its replay buffer holds {len(buffer)} transitions, the checkpoint says "
            f"{entry['size']}; the run folder was changed since"
        )
    return len(buffer)


def loss_state(loss: Any) -> dict:
    """A TorchRL loss's state dict without the stride-0 views of shared parameters, which ``load_state_dict``
    rejects; they are restored from the modules themselves (TorchRL 0.14)."""
    return {key: value for key, value in loss.state_dict().items() if not (value.dim() and value.stride(0) == 0)}


def load_checkpoint(path: str | Path) -> dict:
    """A training checkpoint to resume from (one-line ConfigError when missing or corrupt)."""
    return load_file(path, "train.resume", None, "a checkpoint.pt written by 'mssearch train'")

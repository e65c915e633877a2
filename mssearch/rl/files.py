"""Checkpoint files: atomic saves, and loads whose every failure is a one-line ConfigError naming the file."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf

from mssearch.config import Config, ConfigError


def save_atomic(payload: dict, path: Path) -> None:
    """``torch.save`` into a temporary file beside ``path``, then an atomic rename."""
    temporary = path.with_name(f".{path.name}.tmp")
    torch.save(payload, temporary)
    os.replace(temporary, path)


REPLAY = "replay"


def save_replay(buffer: Any, folder: Path) -> int:
    """Save a TorchRL replay buffer with its own ``dumps`` (storage, sampler, writer, transforms) into
    ``folder/replay``: written beside it first and swapped in, so that a run killed while writing keeps the previous
    copy. Returns the number of transitions saved (nothing is written for an empty buffer). The storage is written
    at its full capacity (``train.buffer_size``), as TorchRL memory-maps it."""
    if len(buffer) == 0:
        return 0
    target, fresh, stale = folder / REPLAY, folder / f".{REPLAY}.new", folder / f".{REPLAY}.old"
    for leftover in (fresh, stale):
        shutil.rmtree(leftover, ignore_errors=True)
    buffer.dumps(fresh)
    if target.exists():
        os.replace(target, stale)
    os.replace(fresh, target)
    shutil.rmtree(stale, ignore_errors=True)
    return len(buffer)


def load_replay(buffer: Any, checkpoint: str | Path, expected: int | None) -> int:
    """Fill ``buffer`` with the replay saved beside ``checkpoint`` (:func:`save_replay`); ``expected`` is the size
    the checkpoint recorded. Returns how many transitions it holds now; a checkpoint without a saved replay (none was
    written yet, or an older version's) resumes with an empty buffer."""
    folder = Path(checkpoint).expanduser().parent / REPLAY
    if not expected or not folder.is_dir():
        return 0
    buffer.loads(folder)
    if len(buffer) != expected:
        raise ConfigError(
            f"train.resume={checkpoint}: its replay buffer holds {len(buffer)} transitions, the checkpoint says "
            f"{expected}; the run folder was changed since"
        )
    return len(buffer)


def loss_state(loss: Any) -> dict:
    """A TorchRL loss's state dict without the stride-0 views of shared parameters, which ``load_state_dict``
    rejects; they are restored from the modules themselves (shared/notes/torchrl-0.14.md)."""
    return {key: value for key, value in loss.state_dict().items() if not (value.dim() and value.stride(0) == 0)}


def load_file(path: str | Path, setting: str, kind: str | None = None, what: str = "a checkpoint") -> dict:
    """The payload of ``path``; ``setting`` names the override that gave it (e.g. ``push.checkpoint``), ``kind``
    the payload's expected ``kind`` field, ``what`` how to describe a right file in the message."""
    path = Path(path).expanduser()
    if not path.is_file():
        raise ConfigError(f"{setting}={path} does not exist; give {what}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as error:  # noqa: BLE001 - any unpickling failure means a corrupt file
        raise ConfigError(f"{setting}={path} is not readable ({type(error).__name__}); give {what}") from None
    if kind is not None and (not isinstance(payload, dict) or payload.get("kind") != kind):
        raise ConfigError(f"{setting}={path} is not {what}")
    return payload


def env_config(config: Any, overrides: dict[str, Any]) -> Any:
    """The typed root config for an environment: the schema, merged with ``config`` and dotted ``overrides``."""
    base = OmegaConf.structured(Config)
    cfg = OmegaConf.merge(base, config) if config is not None else base
    for key, value in overrides.items():
        OmegaConf.update(cfg, key, value)
    return cfg

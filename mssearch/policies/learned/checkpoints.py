"""Checkpoint files of the learned policies: the ones shipped inside the package (``mssearch/checkpoints/``),
used when no checkpoint is given, and loading whose every failure is a one-line ConfigError naming the file.

``mssearch/checkpoints/MANIFEST.json`` lists each file with its SHA-256; each has a model card beside it
(``push_policy.md``, ``asp_policy.md``): the command that trained it, the budget used, its curve and evaluation.
``push.checkpoint=PATH`` / ``asp.checkpoint=PATH`` override them.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch

from mssearch.config import ConfigError
from mssearch.policies.learned.numerics import NETWORK_DTYPE

SHIPPED = Path(__file__).resolve().parents[2] / "checkpoints"
MANIFEST = SHIPPED / "MANIFEST.json"
PUSH_FILE, ASP_FILE, GRASP_FILE = "push_policy.pt", "asp_policy.pt", "grasp_policy.pt"
SELECTION_FILE = "selection_policy.pt"
PUSH_KIND, ASP_KIND = "mssearch-push-policy", "mssearch-asp-policy"  # the ``kind`` of an exported file
GRASP_KIND = "mssearch-grasp-policy"
SELECTION_KIND = "mssearch-selection-policy"


def sha256(path: str | Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def shipped(name: str) -> Path | None:
    """The shipped checkpoint ``name`` (e.g. ``push_policy.pt``), or None when the package has none."""
    path = SHIPPED / name
    return path if path.is_file() else None


def resolve(given: str | None, name: str) -> str | None:
    """``given`` when set, else the shipped checkpoint's path (None when neither exists)."""
    if given:
        return str(given)
    path = shipped(name)
    return str(path) if path is not None else None


def manifest() -> dict[str, dict]:
    """File name -> its manifest entry (``sha256``, ``bytes``, ``card``, training summary)."""
    return json.loads(MANIFEST.read_text()) if MANIFEST.is_file() else {}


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


def load_network(network: torch.nn.Module, state: dict | None, setting: str, path: str | Path, what: str) -> None:
    """Load ``state`` into ``network`` and make it the plug-ins' float64 inference network (``numerics.py``); weights
    of another shape, or none, are a one-line ConfigError: ``SETTING=PATH does not match WHAT``."""
    try:
        network.load_state_dict(state)  # type: ignore[arg-type]
    except (KeyError, RuntimeError, TypeError, AttributeError) as error:
        raise ConfigError(f"{setting}={path} does not match {what} ({str(error).splitlines()[0]})") from None
    network.to(NETWORK_DTYPE).eval()

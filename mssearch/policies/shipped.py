"""The trained policies shipped inside the package (``mssearch/checkpoints/``), used when no checkpoint is given.

``mssearch/checkpoints/MANIFEST.json`` lists each file with its SHA-256; each has a model card beside it
(``push_policy.md``, ``asp_policy.md``): the command that trained it, the budget used, its curve and evaluation.
``push.checkpoint=PATH`` / ``asp.checkpoint=PATH`` override them.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

SHIPPED = Path(__file__).resolve().parent.parent / "checkpoints"
MANIFEST = SHIPPED / "MANIFEST.json"
PUSH_FILE, ASP_FILE = "push_policy.pt", "asp_policy.pt"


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

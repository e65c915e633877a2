"""Episode records: one JSON line per finished episode, appended and flushed the moment it ends."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

RECORDS = "episodes.jsonl"


def _plain(value: object) -> object:
    """JSON for numpy scalars that slip into records."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


class RecordWriter:
    """Appends records to ``episodes.jsonl``; each line is written whole, flushed and fsynced."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        drop_partial_line(self.path)
        self.stream = open(self.path, "a", encoding="utf-8")

    def write(self, record: dict) -> None:
        self.stream.write(json.dumps(record, default=_plain) + "\n")
        self.stream.flush()
        os.fsync(self.stream.fileno())

    def close(self) -> None:
        self.stream.close()

    def __enter__(self) -> RecordWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def drop_partial_line(path: Path) -> None:
    """A run killed mid-write can leave a last line without its newline: cut it so appends stay valid."""
    if not path.exists() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


def read_records(path: Path) -> list[dict]:
    """Every complete record of ``path`` (a truncated last line is ignored)."""
    path = Path(path)
    if not path.exists():
        return []
    records = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


def finished_seeds(records: Iterable[dict]) -> set[int]:
    return {int(record["seed"]) for record in records}

"""Episode records: one JSON line per finished episode, appended and flushed the moment it ends.

:class:`EpisodeRecord` and :class:`ActionRecord` are the layout, written and read only here (:class:`RecordWriter`,
:func:`read_records`). Every line carries ``schema``, the version of that layout: a record of a later version is
refused in one line rather than misread; records written before the field existed (version 0) lack ``split`` and
``rebuilds`` and, in their actions, ``at_rest`` and ``moved_m``, which read as None. Units: ``*_ms``
milliseconds, ``*_s`` seconds, ``moved_m`` metres.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mssearch.config import ConfigError

RECORDS = "episodes.jsonl"
SCHEMA = 1


@dataclass
class ActionRecord:
    """One executed push or grasp (paper §VI-B): its object of interest, the qualities the ASP saw, planning and
    execution times, what happened, and how far (x, y) the object moved: a pushed one in the bin, a lifted one to
    its destination."""

    type: str
    object: str
    is_target: bool
    quality: float
    q_grasp: float
    q_push: float
    planning_ms: float
    grasp_planning_ms: float
    push_planning_ms: float
    asp_ms: float
    execution_s: float
    lifted: bool
    delivered: bool
    bin_collision: bool
    sim_steps: int
    at_rest: bool | None = None
    moved_m: float | None = None


@dataclass
class EpisodeRecord:
    """One episode (rollout.py says when it stops and why): the outcome, counts of decisions, the executed actions,
    the physics faults, the heap (setup, size, seed and its split, target kind, rebuilds, what settled outside the
    bin), its cost in physics steps and wall time, and the stamps of the run that wrote it."""

    success: bool
    stop: str
    n_actions: int
    n_decisions: int
    n_refused: int
    n_blocked: int
    actions: list[ActionRecord]
    faults: list[str]
    setup: int
    heap: int
    seed: int
    target: str
    outside_bin_at_start: list[str]
    sim_steps: int
    wall_s: float
    split: str | None = None
    rebuilds: int | None = None
    config_id: str | None = None
    git_commit: str | None = None
    video: str | None = None
    contact_sheet: str | None = None
    schema: int = SCHEMA
    # The label ``mssearch report`` gives the record's configuration among those it merges; never written.
    label: str = field(default="", compare=False)

    STAMPS = ("config_id", "git_commit", "video", "contact_sheet")  # left out of a line while unset

    def to_dict(self) -> dict[str, Any]:
        """The record as its JSON line holds it."""
        plain = dataclasses.asdict(self)
        del plain["label"]
        return {key: value for key, value in plain.items() if not (key in self.STAMPS and value is None)}

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "a record") -> EpisodeRecord:
        """A record from its JSON line; a later schema, or a field this version does not know, is a one-line
        :class:`ConfigError` naming ``where``."""
        version = int(data.get("schema", 0))
        if version > SCHEMA:
            raise ConfigError(f"{where} has record schema {version}; this mssearch reads up to {SCHEMA}: upgrade it")
        known = {f.name for f in dataclasses.fields(cls)} - {"label"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"{where} has fields no record schema has: {', '.join(unknown)}")
        try:
            actions = [ActionRecord(**action) for action in data["actions"]]
            return cls(**{**data, "actions": actions, "schema": version})
        except TypeError as error:
            raise ConfigError(f"{where} is not an episode record ({error})") from None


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

    def write(self, record: EpisodeRecord) -> None:
        self.stream.write(json.dumps(record.to_dict(), default=_plain) + "\n")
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


def read_records(path: Path) -> list[EpisodeRecord]:
    """Every complete record of ``path`` (a truncated last line is ignored)."""
    path = Path(path)
    if not path.exists():
        return []
    records = []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        try:
            data = json.loads(line)
        except json.JSONDecodeError:
            continue
        records.append(EpisodeRecord.from_dict(data, f"{path}:{number}"))
    return records


def finished_seeds(records: Iterable[EpisodeRecord]) -> set[int]:
    return {record.seed for record in records}


def differences(expected: object, found: object, at: str = "") -> list[str]:
    """Where two records (or their JSON lines, or any nested data) differ, as dotted paths with both values: what
    the golden-record test and ``scripts/same_records.py`` print."""
    if isinstance(expected, dict) and isinstance(found, dict):
        keys = sorted(set(expected) | set(found))
        return [line for key in keys for line in differences(expected.get(key), found.get(key), f"{at}.{key}")]
    if isinstance(expected, list) and isinstance(found, list) and len(expected) == len(found):
        return [line for i, (a, b) in enumerate(zip(expected, found)) for line in differences(a, b, f"{at}[{i}]")]
    return [] if expected == found else [f"{at.lstrip('.')}: {expected!r} -> {found!r}"]

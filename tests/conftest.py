"""Shared fixtures: one world per test module (building a world costs ~0.2 s)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from mssearch.cli import compose_config
from mssearch.sim.factory import make_world
from mssearch.sim.world import World

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cfg():
    return compose_config(["command=render"])


@pytest.fixture(scope="module")
def world(cfg) -> Iterator[World]:
    built = make_world(cfg)
    yield built
    built.close()

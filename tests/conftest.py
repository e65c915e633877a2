"""Shared fixtures: one world per test module (building a world costs ~0.2 s)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from mssearch.cli import experiment_for
from mssearch.eval.records import EpisodeRecord
from mssearch.sim.factory import make_world
from mssearch.sim.world import World

REPO = Path(__file__).resolve().parents[1]


def assert_stop_is_consistent(record: EpisodeRecord, max_actions: int) -> None:
    """The record's stop reason agrees with the rest of it (the stop criteria of mssearch/eval/rollout.py)."""
    stop, actions = record.stop, record.actions
    assert record.success == (stop == "success") and record.n_actions == len(actions) <= max_actions
    assert (stop == "max_actions") == (len(actions) == max_actions and stop not in {"success", "target_left_bin"})
    if stop == "success":
        assert actions and actions[-1].type == "grasp" and actions[-1].is_target and actions[-1].delivered
    if stop == "no_action":
        assert len(actions) < max_actions and record.n_decisions > 0
    assert all(action.type in {"grasp", "push"} for action in actions)
    assert stop in {"success", "target_left_bin", "max_actions", "no_action"}


@pytest.fixture(scope="module")
def cfg():
    return experiment_for(["command=render"])


@pytest.fixture(scope="module")
def world(cfg) -> Iterator[World]:
    built = make_world(cfg.world)
    yield built
    built.close()

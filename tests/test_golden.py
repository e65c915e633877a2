"""Golden records: two stored test episodes of each setup 1-5 rerun and compared field by field (timings aside).

``golden/records.jsonl`` holds the first two seeds (3,000,000 and 3,000,001) of each heap-20 cell of the report's
test sweep (``docs/results/test300/``, docs/results.md), as ``mssearch eval`` wrote them, without their wall-clock
fields, configuration id, commit and layout version. Any change that moves an episode (a physics setting, a planner,
a tie-break, a network) fails here, so a change that moves records cannot land unnoticed. A change meant to move
them reruns the report cells and rewrites this file from them: ``python tests/test_golden.py SWEEP_DIR``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from mssearch.eval.records import differences
from mssearch.eval.rollout import outcome_of as comparable  # a record as the golden file keeps it

GOLDEN = Path(__file__).parent / "golden" / "records.jsonl"
SEEDS = (3_000_000, 3_000_001)
HEAP = 20


def golden(setup: int) -> list[dict]:
    rows = [json.loads(line) for line in GOLDEN.read_text().splitlines() if line.strip()]
    return [row for row in rows if row["setup"] == setup]


@pytest.mark.slow
@pytest.mark.parametrize("setup", [1, 2, 3, 4, 5])
def test_stored_test_episodes_rerun_to_the_same_record(setup: int, tmp_path: Path) -> None:
    from mssearch.cli import experiment_for
    from mssearch.eval.evaluator import EpisodeRunner

    stored = golden(setup)
    assert [row["seed"] for row in stored] == list(SEEDS), f"golden records of setup {setup} are missing"
    runner = EpisodeRunner(experiment_for(["command=eval", f"setup='{setup}'", f"heap={HEAP}"]), tmp_path)
    try:
        for row in stored:
            found = differences(row, comparable(runner.run(row["seed"])))
            assert not found, f"setup {setup} seed {row['seed']}: " + "; ".join(found[:5])
    finally:
        runner.world.close()


def test_a_moved_field_is_named_by_its_path() -> None:
    record = {"success": True, "actions": [{"type": "grasp", "lifted": True}, {"type": "push"}]}
    moved = {"success": True, "actions": [{"type": "grasp", "lifted": False}, {"type": "push"}]}
    assert differences(record, moved) == ["actions[0].lifted: True -> False"]
    assert differences(record, {**record, "actions": record["actions"][:1]})  # an action fewer
    assert not differences(record, json.loads(json.dumps(record)))


def write_golden(sweep: Path) -> None:
    """Rewrite the golden file from a sweep's heap-20 cells (``setup<N>_heap20_*/episodes.jsonl``)."""
    rows = []
    for setup in (1, 2, 3, 4, 5):
        (cell,) = sorted(sweep.glob(f"setup{setup}_heap{HEAP}_*"))
        records = {row["seed"]: row for row in map(json.loads, (cell / "episodes.jsonl").read_text().splitlines())}
        rows += [comparable(records[seed]) for seed in SEEDS]
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text("".join(json.dumps(row, sort_keys=True) + "\n" for row in rows))


if __name__ == "__main__":
    write_golden(Path(sys.argv[1]))

"""Whether two sweeps of the same cells wrote the same episodes: the check a refactor must pass.

    python scripts/same_records.py BEFORE_SWEEP AFTER_SWEEP

Each cell (``setup<N>_heap<H>_<job>/episodes.jsonl``) of the first sweep is matched with the cell of the same
setup and heap in the second, and every record of a seed is compared field by field, the wall-clock fields and
the stamps of the run (config id, commit, schema version) aside. Prints one row per cell and the first fields
that differ; exits 1 when any record differs or is missing.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from mssearch.eval.records import differences
from mssearch.eval.rollout import outcome_of


def cells(sweep: Path) -> dict[tuple[int, int], dict[int, dict]]:
    """(setup, heap) -> seed -> record, of every cell of ``sweep``."""
    found = {}
    for path in sorted(sweep.glob("setup*_heap*/episodes.jsonl")):
        match = re.match(r"setup(\d+)_heap(\d+)_", path.parent.name)
        if match:
            records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
            found[int(match[1]), int(match[2])] = {record["seed"]: record for record in records}
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args()
    before, after = cells(args.before), cells(args.after)
    failed = False
    total = 0
    for key, records in sorted(before.items()):
        other = after.get(key, {})
        moved = []
        for seed, record in sorted(records.items()):
            if seed not in other:
                moved.append(f"seed {seed}: missing")
                continue
            found = differences(outcome_of(record), outcome_of(other[seed]))
            if found:
                moved.append(f"seed {seed}: " + "; ".join(found[:3]))
        total += len(records)
        failed |= bool(moved)
        same = len(records) - len(moved)
        print(f"setup {key[0]} heap {key[1]}: {same}/{len(records)} identical" + ("" if not moved else f"; {moved[0]}"))
    print(f"{total} episodes compared: {'some differ' if failed else 'all identical'}")
    return 1 if failed or not before else 0


if __name__ == "__main__":
    sys.exit(main())

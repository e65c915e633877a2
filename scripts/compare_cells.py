"""Two record folders of the same setup on the same heaps, side by side: what a change to the work cell moved.

    python scripts/compare_cells.py BEFORE_DIR AFTER_DIR [BEFORE_DIR AFTER_DIR ...]

For each pair of folders (each holding an ``episodes.jsonl`` of ``mssearch eval``), on the seeds both ran: success
within 17 actions, the heaps only one retrieved and McNemar's exact p, the difference these heaps could detect,
the first actions' grasps compared from the same state (lost / gained), and per primitive the outcome rates (grasps
lifted per attempt, lifted occluders delivered to the secondary bin, lifted targets delivered, bin collisions per
push), physics steps and wall seconds per executed action. Prints a Markdown table (one row per folder) for
docs/results.md.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import pandas as pd

from mssearch.eval.records import RECORDS, EpisodeRecord, read_records
from mssearch.eval.report import paired


def _rates(records: list[EpisodeRecord]) -> dict:
    actions = pd.DataFrame([dataclasses.asdict(action) for record in records for action in record.actions])
    grasps, pushes = actions[actions["type"] == "grasp"], actions[actions["type"] == "push"]
    lifted = grasps[grasps["lifted"]]
    occluders, targets = lifted[~lifted["is_target"]], lifted[lifted["is_target"]]
    return {
        "actions": len(actions),
        "grasps lifted": f"{len(lifted)}/{len(grasps)} ({len(lifted) / max(1, len(grasps)):.0%})",
        "occluders delivered": f"{int(occluders['delivered'].sum())}/{len(occluders)}",
        "targets delivered": f"{int(targets['delivered'].sum())}/{len(targets)}",
        "bin collisions per push": round(float(pushes["bin_collision"].mean()), 3) if len(pushes) else float("nan"),
        "sim steps per action": round(sum(r.sim_steps for r in records) / max(1, len(actions))),
        "wall s per action": round(sum(r.wall_s for r in records) / max(1, len(actions)), 3),
    }


def _first_grasps(before: list[EpisodeRecord], after: list[EpisodeRecord]) -> str:
    """The grasp primitive compared from one state: on the heaps where both cells' first action grasped the same
    object (the heap as built, so the same state), how many lifted only before (lost) and only after (gained), of how
    many. Rates over all attempts mix in the states the episodes reach once they have diverged."""
    pairs = [
        (b.actions[0].lifted, a.actions[0].lifted)
        for b, a in zip(before, after)
        if b.actions
        and a.actions
        and b.actions[0].type == a.actions[0].type == "grasp"
        and b.actions[0].object == a.actions[0].object
    ]
    lost = sum(bool(b) and not a for b, a in pairs)
    gained = sum(bool(a) and not b for b, a in pairs)
    return f"{lost} / {gained} of {len(pairs)}"


def compare(before: Path, after: Path) -> list[dict]:
    first = {r.seed: r for r in read_records(before / RECORDS)}
    second = {r.seed: r for r in read_records(after / RECORDS)}
    seeds = sorted(set(first) & set(second))
    cells = {"before": [first[s] for s in seeds], "after": [second[s] for s in seeds]}
    # The report's paired comparison, the two folders told apart as configurations "before" and "after".
    labelled = [dataclasses.replace(record, label=name) for name, records in cells.items() for record in records]
    (pair,) = paired(labelled).to_dict("records")
    if pair["first"].startswith("after"):  # groups are compared in sorted order, "after" first: turn it round
        pair = {**pair, "up": pair["down"], "down": pair["up"]}
    rows = []
    for name, records in cells.items():
        row = {
            "cell": f"setup {records[0].setup}, heap {records[0].heap}, {name}",
            "heaps": len(seeds),
            "within 17": sum(r.success and r.n_actions <= 17 for r in records),
            "within 25": sum(r.success for r in records),
        }
        if name == "after":
            row["up / down"] = f"{pair['up']} / {pair['down']}"
            row["McNemar p"] = round(pair["mcnemar_p"], 2)
            row["detectable points"] = round(pair["detectable_points"], 1)
            row["first-action grasps lost / gained"] = _first_grasps(cells["before"], cells["after"])
        rows.append({**row, **_rates(records)})
    return rows


def main(folders: list[str]) -> None:
    if len(folders) < 2 or len(folders) % 2:
        raise SystemExit("usage: python scripts/compare_cells.py BEFORE_DIR AFTER_DIR [BEFORE_DIR AFTER_DIR ...]")
    rows = []
    for before, after in zip(folders[::2], folders[1::2]):
        rows += compare(Path(before), Path(after))
    print(pd.DataFrame(rows).astype(object).fillna("").to_markdown(index=False))


if __name__ == "__main__":
    main(sys.argv[1:])

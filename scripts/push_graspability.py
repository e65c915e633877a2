"""What the target pushes of stored episodes did to the target's grasp value, cell by cell.

    python scripts/push_graspability.py CELL [CELL ...]

A record's action holds ``q_grasp``, the quality of the grasp the grasp policy offered on the acted-on object at
that decision (for the learned grasp its P(lift)). For every push of the target followed by a decision on the
target (in setups 1-4 every decision is on the target), the grasp value before the push is that push's
``q_grasp`` and after it the next decision's. Per cell: those pushes, the mean gain, the shares after which the
target became graspable by the ASP's threshold (``GRASPABLE``, below it before, at or above it after) and stopped
being so, and the share of episodes in which the target was pushed and never grasped. The grasp network's view,
not physics: the physics oracle (``eval.oracle``) is the judge of a decision, at about a minute a decision.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from mssearch.rl.push.evaluation import GRASPABLE


def cell_rows(cell: Path) -> dict:
    pushes, episodes, pushed_never_grasped, success = [], 0, 0, 0
    with open(cell / "episodes.jsonl", encoding="utf-8") as records:
        for line in records:
            record = json.loads(line)
            episodes += 1
            success += bool(record["success"]) and record["n_actions"] <= 17
            actions = record["actions"][:17]
            on_target = [action for action in actions if action["is_target"]]
            if any(a["type"] == "push" for a in on_target) and not any(a["type"] == "grasp" for a in on_target):
                pushed_never_grasped += 1
            for first, second in zip(actions, actions[1:]):
                if first["type"] == "push" and first["is_target"] and second["is_target"]:
                    pushes.append((first["q_grasp"], second["q_grasp"]))
    frame = pd.DataFrame(pushes, columns=["before", "after"])
    return {
        "cell": cell.name,
        "episodes": episodes,
        "success_within_17": success / episodes,
        "target_pushes": len(frame),
        "mean_before": frame["before"].mean(),
        "mean_gain": (frame["after"] - frame["before"]).mean(),
        "made_graspable": ((frame["before"] < GRASPABLE) & (frame["after"] >= GRASPABLE)).mean(),
        "made_ungraspable": ((frame["before"] >= GRASPABLE) & (frame["after"] < GRASPABLE)).mean(),
        "pushed_never_grasped": pushed_never_grasped / episodes,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cells", type=Path, nargs="+")
    args = parser.parse_args()
    table = pd.DataFrame([cell_rows(cell) for cell in args.cells])
    print(table.to_markdown(index=False, floatfmt=".3f"))


if __name__ == "__main__":
    main()

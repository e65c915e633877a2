"""Each kind of the object set alone in the bin: how often the grasp planner and the physics deliver it.

    python scripts/graspable.py [--drops 10] [overrides, e.g. objects=urdf_dir objects.root=PATH]

Prints one row per kind (``mssearch/eval/graspable.py``) and how many kinds are delivered in at least half of
their drops.
"""

from __future__ import annotations

import argparse

from mssearch.cli import experiment_for
from mssearch.eval.graspable import graspable


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drops", type=int, default=10, help="drops per kind")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides (the world and the grasp planner)")
    args = parser.parse_args()
    table = graspable(experiment_for(args.overrides), args.drops)
    print(table.to_string(index=False))
    shares = table["delivered"] / table["drops"]
    print(f"kinds delivered in at least half of their drops: {int((shares >= 0.5).sum())} of {len(table)}")


if __name__ == "__main__":
    main()

"""How graspable each kind is alone in the bin, planned and grasped in physics (``scripts/graspable.py``)."""

from __future__ import annotations

from mssearch.eval.graspable import graspable


def test_graspable_delivers_easy_kinds_and_flags_impossible_ones(cfg) -> None:
    table = graspable(cfg, drops=2).set_index("kind")
    assert len(table) == 29  # every built-in kind has its row
    # A foam brick and a tennis ball fit the open pads in every pose: planned, lifted and delivered each time.
    for name in ("foam_brick", "tennis_ball"):
        assert table.loc[name, ["planned", "lifted", "delivered"]].tolist() == [2, 2, 2], table.loc[name]
    # The master chef can (102 mm across) never fits the 78 mm pad gap: no plan, and it is not a target.
    can = table.loc["master_chef_can"]
    assert can["planned"] == 0 and can["lifted"] == 0 and not can["target"]
    assert table["target"].sum() == 27  # all but the wood block and the master chef can

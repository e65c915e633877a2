"""The ``graspable`` bench suite: each kind alone in the bin, planned and grasped in physics."""

from __future__ import annotations

from omegaconf import OmegaConf

from mssearch.bench import bench_graspable


def test_graspable_suite_delivers_easy_kinds_and_flags_impossible_ones(cfg) -> None:
    run = OmegaConf.merge(cfg, {"bench": {"repeats": 2}})
    rows = {row.metric: row for row in bench_graspable(run)}
    kinds = [metric for metric in rows if metric.startswith("alone in the bin: ")]
    assert len(kinds) == 29  # every built-in kind has its row
    # A foam brick and a tennis ball fit the open pads in every pose: planned, lifted and delivered each time.
    for name in ("foam_brick", "tennis_ball"):
        row = rows[f"alone in the bin: {name}"]
        assert row.value == 1.0 and row.detail.startswith("planned 2/2, lifted 2/2"), row
    # The master chef can (102 mm across) never fits the 78 mm pad gap: no plan, and it is not a target.
    can = rows["alone in the bin: master_chef_can"]
    assert can.value == 0.0 and can.detail == "planned 0/2, lifted 0/2, not a target"
    summary = rows["kinds delivered in at least half of their drops"]
    assert summary.value == sum(rows[k].value >= 0.5 for k in kinds) and summary.detail.startswith("of 29; ")

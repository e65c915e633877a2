"""The step ledger and ``mssearch bench profile``: every physics step is counted under the phase it ran in."""

from __future__ import annotations

from mssearch.bench.profile import bench_profile
from mssearch.cli import experiment_for
from mssearch.eval.rollout import run_episode
from mssearch.policies.setups import make_policy
from mssearch.sim.factory import make_world


def test_the_ledger_counts_every_step_of_an_episode_under_its_phase() -> None:
    """The ledger's steps add up to the record's ``sim_steps`` (heap settling included), and an episode's pushes
    and grasps show up under their phases: nothing steps the world around the ledger."""
    cfg = experiment_for(["command=eval", "heap=10"])
    world = make_world(cfg.world)
    try:
        record = run_episode(world, make_policy(cfg.setup), 10_000, 10, 1, 6, 50).record
        ledger = world.ledger
        assert sum(ledger.steps.values()) == record.sim_steps > 0
        assert ledger.steps["settle"] > 0 and "idle" not in ledger.steps
        kinds = {action.type for action in record.actions}
        phases = {phase.split(".")[0] for phase in ledger.steps if phase != "settle"}
        assert kinds <= phases
        assert all(seconds > 0 for seconds in ledger.seconds.values())
        for action in record.actions:
            assert action.moved_m is not None and action.moved_m >= 0
    finally:
        world.close()


def test_bench_profile_splits_a_setups_time_into_rows() -> None:
    cfg = experiment_for(["command=bench", "bench.suite=profile", "bench.profile_setups=[1]", "eval.max_actions=2"])
    rows = {row.metric: row for row in bench_profile(cfg)}
    assert rows["setup 1: wall s per executed action (profiled)"].value > 0
    physics = [row for name, row in rows.items() if name.startswith("setup 1: physics ") and "steps" not in name]
    assert any(".lift" in row.metric or ".line" in row.metric for row in physics)
    # The parts lie inside the whole: physics, rendering and planning together take less than the profiled wall.
    parts = sum(row.value for row in physics) + rows["setup 1: rendering"].value
    assert 0 < parts < 1000 * rows["setup 1: wall s per executed action (profiled)"].value
    for name in ("rendering", "heap building and settling", "analytic grasp planning", "FSP planning"):
        assert rows[f"setup 1: {name}"].value > 0, name

"""The physics oracle of grasp decisions (mssearch/eval/oracle.py): it leaves the episode alone, its labels
reproduce, and its table counts what it should."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mssearch.cli import experiment_for
from mssearch.eval.evaluator import EpisodeRunner
from mssearch.eval.oracle import execute_candidate, oracle_table, read_oracle
from mssearch.eval.rollout import outcome_of
from mssearch.perception.scene import observe
from mssearch.policies.grasp import AntipodalGraspPlanner
from mssearch.policies.learned.grasp_candidates import sample_candidates
from mssearch.seeds import split_seeds
from mssearch.sim.factory import make_world


def _eval(tmp_path: Path, *overrides: str) -> EpisodeRunner:
    spec = experiment_for(["command=eval", "setup='2'", "heap=10", "eval.max_actions=3", *overrides])
    return EpisodeRunner(spec, tmp_path)


def _plain_and_judged(tmp_path: Path, seed: int, settings: list[str], oracle: list[str]) -> tuple:
    """The episode of ``seed`` run without the oracle and with it: both records and the oracle's rows."""
    plain = EpisodeRunner(experiment_for(settings), tmp_path / "plain")
    judged = EpisodeRunner(experiment_for([*settings, *oracle, "eval.split=validation"]), tmp_path / "judged")
    try:
        return plain.run(seed), judged.run(seed), judged.oracle.rows
    finally:
        plain.close()
        judged.close()


def test_the_oracle_leaves_the_episode_as_it_was_and_judges_each_decision(tmp_path: Path) -> None:
    seed = split_seeds("validation", 1)[0]
    settings = ["command=eval", "setup='2'", "heap=10", "eval.max_actions=3"]
    oracle = ["eval.oracle.candidates=4", "eval.oracle.tilted=4"]
    before, after, rows = _plain_and_judged(tmp_path, seed, settings, oracle)
    assert outcome_of(before.to_dict()) == outcome_of(after.to_dict())  # the same record, field by field
    assert [row["actions"] for row in rows] == list(range(len(rows)))  # one row per observed scene
    assert len(rows) >= after.n_actions
    assert all(row["judged"] == row["known"] for row in rows)  # eval.oracle.every=1: every known decision
    known = [row for row in rows if row["judged"]]
    assert known, "a heap of 10 shows its target at least once"
    for row in known:
        assert set(row["judges"]) == {"analytic", "learned"}
        for entry in row["judges"].values():
            assert entry["offered"] <= entry["planned"]
            assert (entry["lifted"] is None) == (not entry["planned"])
        lifted_by_judge = any(entry["lifted"] for entry in row["judges"].values())
        assert row["graspable_top_down"] == (lifted_by_judge or row["lifting"] > 0)
        assert row["graspable"] == (row["graspable_top_down"] or row["lifting_tilted"] > 0)
        assert row["tried"] <= 4 + 4 and len(row["analytic_refusals"]) == row["lifting"]
        assert sum(row["not_executed"].values()) <= row["tried"]
    (written,) = (tmp_path / "judged" / "oracle").glob("oracle_seed*.jsonl")  # written with the episode
    assert [json.loads(line) for line in written.read_text().splitlines()] == rows
    table = read_oracle([tmp_path])
    assert len(table) == sum(2 if row["known"] else 1 for row in rows)  # ... one row per decision and judge


def test_judges_that_check_reach_leave_the_episode_as_it_was(tmp_path: Path) -> None:
    """``learned_grasp.reach`` asks the robot's own model (the IK twin and its bins), never the world: an episode
    whose judges check the reach of their candidates is the episode without the oracle. (Asked in the world, the
    joint resets, though undone, reorder its broadphase: on this heap the first grasp then moved the target 1.3 mm
    further.)"""
    seed = split_seeds("validation", 5)[4]
    settings = ["command=eval", "setup='2'", "heap=20", "eval.max_actions=1", "learned_grasp.reach=8"]
    oracle = ["eval.oracle.candidates=1", "eval.oracle.tilted=0"]
    before, after, rows = _plain_and_judged(tmp_path, seed, settings, oracle)
    assert outcome_of(before.to_dict()) == outcome_of(after.to_dict())
    assert rows[0]["judged"] and rows[0]["judges"]["learned"]["planned"]


RUN1 = Path(__file__).parents[1] / "docs" / "grasp_training" / "run1" / "grasp_policy.pt"


def test_more_networks_are_judged_by_name_each_with_its_own_checkpoint() -> None:
    from mssearch.policies.learned import checkpoints

    spec = experiment_for(
        ["command=eval", "eval.split=validation", "eval.oracle.candidates=2", f"+eval.oracle.networks.run1={RUN1}"]
    )
    assert [name for name, _ in spec.judges] == ["analytic", "learned", "run1"]
    (_, shipped), (_, run1) = spec.judges[1:]
    assert run1.name == "learned" and run1.checkpoint == str(RUN1)
    assert run1.sha256 == checkpoints.sha256(RUN1) != shipped.sha256


def test_every_nth_decision_is_judged(tmp_path: Path) -> None:
    seed = split_seeds("validation", 2)[1]  # three actions, the target known throughout
    runner = _eval(
        tmp_path,
        "eval.oracle.candidates=2",
        "eval.oracle.every=2",
        "eval.split=validation",
        "eval.oracle.grasps=[analytic]",
        f"+eval.oracle.networks.run1={RUN1}",
    )
    try:
        runner.run(seed)
        rows = runner.oracle.rows
    finally:
        runner.close()
    assert [row["judged"] for row in rows] == [row["known"] and row["actions"] % 2 == 0 for row in rows]
    assert all(set(row["judges"]) == {"analytic", "run1"} for row in rows if row["judged"])
    assert all(("graspable" in row) == row["judged"] for row in rows)
    assert len(rows) >= 3 and sum(row["judged"] for row in rows) >= 2


def test_a_tilted_grasp_lifts_in_physics_and_one_out_of_reach_is_refused_before_anything_moves() -> None:
    from mssearch.sim import primitives
    from mssearch.sim.objects import builtin_kinds

    spec = experiment_for(["command=render"])
    world = make_world(spec.world)
    try:
        bottle = next(kind for kind in builtin_kinds() if kind.name == "mustard_bottle")
        world.arrange([(bottle, [0.45, -0.05, 0.12], [0.0, 0.0, math.sin(0.2), math.cos(0.2)])])
        scene = observe(world, world.render(), 50)
        plan = AntipodalGraspPlanner(spec.setup.section("grasp")).plan(scene, world.target)
        assert plan is not None
        state = world.save_state()
        world.restore_state(state)
        poses = [world.pose(body)[0] for body in world.objects]
        far = primitives.lift(world, plan.centre, plan.axis_angle, plan.width, plan.depth, True, (math.radians(80), 0))
        assert (far.executed, far.reason, far.sim_steps) == (False, "unreachable", 0)
        assert np.allclose([world.pose(body)[0] for body in world.objects], poses)
        for tilt in ((math.radians(25), 0.0), (0.0, math.radians(25))):  # about and across the closing axis
            world.restore_state(state)
            outcome = primitives.lift(world, plan.centre, plan.axis_angle, plan.width, plan.depth, True, tilt)
            assert outcome.executed and outcome.lifted and outcome.grasped == world.target, tilt
            _, orientation = world.panda.tool_pose()
            down = np.array(world.physics.p.getMatrixFromQuaternion(orientation.tolist())).reshape(3, 3)[:, 2]
            assert math.isclose(math.degrees(math.acos(-down[2])), 25.0, abs_tol=1.0)  # the hand leans 25 degrees
    finally:
        world.close()


def test_a_label_reproduces_from_the_same_saved_state_in_another_world(tmp_path: Path) -> None:
    from mssearch.eval.oracle import execute_plan
    from mssearch.eval.rollout import execute_decision
    from mssearch.policies.setups import make_policy

    spec = experiment_for(["command=eval", "setup='2'", "heap=20"])
    episode, oracle = make_world(spec.world), make_world(spec.world)
    planner = AntipodalGraspPlanner(spec.setup.section("grasp"))
    policy = make_policy(spec.setup)
    outcomes = []
    try:
        for index, seed in enumerate(split_seeds("validation", 5)[3:]):  # two trials: a file restored after another
            episode.new_trial(seed, 20)
            oracle.new_trial(seed, 20)
            policy.begin_episode(seed)
            scene = observe(episode, episode.render(), spec.world.min_target_pixels)
            push = next(d for d in policy.decisions(scene) if d.action != "skip")
            assert execute_decision(episode, push).executed  # the state to restore is not the fresh heap
            scene = observe(episode, episode.render(), spec.world.min_target_pixels)
            poses = np.array([episode.pose(body)[0] for body in episode.objects])
            oracle.restore_state(episode.save_state_file(tmp_path / f"state_{index}.bullet"))
            assert np.array_equal([oracle.pose(body)[0] for body in oracle.objects], poses)
            there, here = oracle.save_state(), episode.save_state()
            plans = [plan for plan in (planner.plan(scene, ooi) for ooi in sorted(scene.masks)) if plan][:3]
            drawn = sample_candidates(scene, episode.target, np.random.default_rng(0), 3, spec.setup.section("grasp"))
            first = [execute_plan(oracle, there, plan) for plan in plans]
            first += [execute_candidate(oracle, there, scene, candidate) for candidate in drawn]
            again = [execute_plan(oracle, there, plan) for plan in reversed(plans)][::-1]
            again += [execute_candidate(oracle, there, scene, candidate) for candidate in drawn]
            mine = [execute_plan(episode, here, plan) for plan in plans]  # the episode's world, its own copy
            mine += [execute_candidate(episode, here, scene, candidate) for candidate in drawn]
            assert first == again  # the same outcome from the same state, in any order, after another trial
            # The other world agrees on most: the same state, but Bullet's contact order there has another history.
            agree = sum(one == other for one, other in zip(first, mine))
            assert agree >= len(first) - 2, (first, mine)
            outcomes += first
    finally:
        episode.close()
        oracle.close()
    assert any(outcome.executed for outcome in outcomes)


def test_the_analytic_refusal_is_empty_exactly_where_the_planner_accepts_a_grasp() -> None:
    spec = experiment_for(["command=eval", "setup='2'", "heap=20"])
    world = make_world(spec.world)
    try:
        world.new_trial(split_seeds("validation", 3)[2], 20)
        scene = observe(world, world.render(), spec.world.min_target_pixels)
        planner = AntipodalGraspPlanner(spec.setup.section("grasp"))
        grasp = spec.setup.section("grasp")
        reasons: set[str] = set()
        for ooi in sorted(scene.masks)[:8]:
            drawn = sample_candidates(scene, ooi, np.random.default_rng(ooi), 24, grasp)
            grasps = [(c.centre_uv, c.angle) for c in drawn]
            off = [((c.centre_uv[0] + 400.0, c.centre_uv[1]), c.angle) for c in drawn[:2]]
            refusals = planner.refusals_at(scene, ooi, grasps + off)
            qualities = planner.qualities_at(scene, ooi, grasps)
            assert [reason == "" for reason in refusals[: len(grasps)]] == [q >= 0 for q in qualities]
            assert refusals[len(grasps) :] == ["off_mask"] * len(off)
            reasons |= set(refusals)
        assert reasons <= {
            "",
            "off_mask",
            "too_wide",
            "not_antipodal",
            "off_centre",
            "fingers_blocked",
            "too_thin",
            "bin_wall",
        }
        assert len(reasons - {""}) >= 2  # a heap's sampled grasps fail more than one check
    finally:
        world.close()


def test_the_table_counts_precision_and_recall_per_kind() -> None:
    def row(target: str, graspable: bool, offered: bool, lifted: bool | None) -> dict:
        return {
            "judged": True,
            "target": target,
            "graspable": graspable,
            "graspable_top_down": graspable,
            "judge": "analytic",
            "offered": offered,
            "lifted": lifted,
        }

    frame = pd.DataFrame(
        [
            row("mug", True, True, True),  # offered and lifting
            row("mug", True, True, False),  # offered, did not lift, another grasp would have
            row("mug", False, True, False),  # offered, nothing lifts
            row("mug", True, False, True),  # planned below its threshold: not offered, though it lifts
            {**row("mug", True, True, False), "refused": "bin_collision"},  # offered, refused before it moved
            row("banana", False, False, None),
            {"judged": False, "target": "banana", "judge": None},
        ]
    )
    table = oracle_table(frame).set_index(["judge", "target"])
    mug = table.loc[("analytic", "mug")]
    assert (mug.decisions, mug.graspable, mug.offered, mug.offered_lifting) == (5, 4, 4, 1)
    assert mug.offered_refused == 1
    assert math.isclose(mug.precision, 1 / 4) and math.isclose(mug.recall, 1 / 4)
    banana = table.loc[("analytic", "banana")]
    assert banana.decisions == 1 and np.isnan(banana.precision) and np.isnan(banana.recall)
    assert table.loc[("analytic", "all")].decisions == 6  # the unknown target is no decision


def test_the_reliability_table_bins_executed_plans_by_quality() -> None:
    from mssearch.eval.oracle import reliability_table

    def row(quality: float, lifted: bool, refused: str | None = None) -> dict:
        return {
            "judged": True,
            "judge": "learned",
            "planned": True,
            "quality": quality,
            "lifted": lifted,
            "refused": refused,
        }

    frame = pd.DataFrame([row(0.91, True), row(0.95, False), row(0.97, True, "bin_collision"), row(0.12, False)])
    table = reliability_table(frame).set_index("bin")
    assert list(table.index) == [1, 9] and table.loc[9, "grasps"] == 2  # the refused plan has no outcome
    assert table.loc[9, "lifted"] == 0.5 and table.loc[9, "quality"] == pytest.approx(0.93)


def test_the_threshold_table_offers_each_plan_from_its_quality() -> None:
    from mssearch.eval.oracle import threshold_table

    def row(quality: float | None, lifted: bool | None, graspable: bool) -> dict:
        planned = quality is not None
        return {
            "judged": True,
            "judge": "new",
            "planned": planned,
            "quality": quality,
            "lifted": lifted,
            "graspable": graspable,
        }

    frame = pd.DataFrame(
        [
            row(0.95, True, True),
            row(0.85, False, True),
            row(0.55, True, True),
            row(None, None, True),
            row(0.35, False, False),
        ]
    )
    table = threshold_table(frame, (0.5, 0.9)).set_index("threshold")
    assert list(table["offered"]) == [3, 1] and list(table["offered_lifting"]) == [2, 1]
    assert table.loc[0.5, "precision"] == pytest.approx(2 / 3) and table.loc[0.5, "recall"] == pytest.approx(2 / 4)
    assert table.loc[0.9, "precision"] == 1.0 and table.loc[0.9, "recall"] == pytest.approx(1 / 4)
    assert set(table["graspable"]) == {4}


@pytest.mark.parametrize("exhaustive", [False])
def test_rows_round_trip_through_the_file(tmp_path: Path, exhaustive: bool) -> None:
    from mssearch.eval.oracle import write_oracle

    rows = [
        {
            "seed": 5,
            "actions": 0,
            "known": True,
            "target": "mug",
            "graspable": True,
            "judges": {"analytic": {"offered": True, "lifted": True}},
        }
    ]
    path = write_oracle(tmp_path / "cell", 5, rows)
    assert json.loads(path.read_text()) == rows[0]
    frame = read_oracle([tmp_path])
    assert list(frame["cell"]) == ["cell"] and list(frame["judge"]) == ["analytic"]

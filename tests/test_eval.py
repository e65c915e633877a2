"""Rollouts and their stop criteria, the evaluator's workers and resume, and the reports."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from mssearch.cli import experiment_for
from mssearch.config import ConfigError
from mssearch.eval.evaluator import evaluate, evaluation_seeds
from mssearch.eval.records import SCHEMA, ActionRecord, EpisodeRecord, RecordWriter, read_records
from mssearch.eval.report import success_vs_actions, summary, wilson_interval, write_reports
from mssearch.eval.rollout import play, timing_free
from mssearch.policies.fsp import PlannedPush
from mssearch.policies.hierarchy import Decision, HeuristicAsp, HierarchicalPolicy, RepeatGuard
from mssearch.policies.setups import make_policy
from mssearch.seeds import Split, split_of
from mssearch.sim.objects import builtin_kinds
from mssearch.sim.world import World

KINDS = {kind.name: kind for kind in builtin_kinds()}


def _yaw(angle: float) -> list[float]:
    return [0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]


class _Never:
    def select(self, scene: object, ooi: int, q_grasp: float, q_push: float) -> str:
        return "skip"


class _AlwaysPush:
    def select(self, scene: object, ooi: int, q_grasp: float, q_push: float) -> str:
        return "push"


def test_success_when_the_target_reaches_the_drop_region(world: World, cfg) -> None:
    world.arrange(
        [(KINDS["sugar_box"], [0.5, 0.05, 0.12], _yaw(0.3)), (KINDS["tennis_ball"], [0.38, -0.15, 0.05], _yaw(0))]
    )
    record = play(world, make_policy(cfg.setup), seed=0, max_actions=25, min_target_pixels=50)
    assert record.stop == "success" and record.success
    assert record.n_actions == 1 and record.actions[0].type == "grasp" and record.actions[0].is_target
    assert world.target_in_drop_region()


def test_no_action_when_every_object_is_skipped(world: World, cfg) -> None:
    world.arrange([(KINDS["sugar_box"], [0.5, 0.05, 0.12], _yaw(0.3))])
    policy = make_policy(cfg.setup)
    policy.asp = _Never()
    record = play(world, policy, seed=0, max_actions=25, min_target_pixels=50)
    assert record.stop == "no_action" and record.n_actions == 0 and record.n_decisions == 1


def test_max_actions_counts_executed_actions_only(world: World, cfg) -> None:
    world.arrange([(KINDS["tomato_soup_can"], [0.5, 0.0, 0.1], _yaw(0.0))])
    policy = make_policy(cfg.setup)
    policy.asp = _AlwaysPush()
    record = play(world, policy, seed=0, max_actions=2, min_target_pixels=50)
    assert record.stop == "max_actions" and record.n_actions == 2
    assert all(action.type == "push" for action in record.actions)


class _PushBeside:
    """The same push every time, through the free space beside the OOI: executed, it moves nothing."""

    def plan(self, scene: object, ooi: int) -> PlannedPush:
        return PlannedPush((0.45, 0.12, 0.04), 0.0, 0.0, 0.05, 0.9, (0.0, 0.0), (0.0, 0.0))


@pytest.mark.parametrize("guarded", [False, True])
def test_an_action_that_moved_nothing_is_not_repeated(world: World, guarded: bool) -> None:
    world.arrange([(KINDS["tomato_soup_can"], [0.5, 0.0, 0.1], _yaw(0.0))])
    policy = make_policy(experiment_for([]).setup)
    assert policy.repeat_guard is not None  # every setup's hierarchy has it
    if not guarded:
        policy.repeat_guard = None
    policy.push_policy, policy.asp = _PushBeside(), _AlwaysPush()
    record = play(world, policy, seed=0, max_actions=4, min_target_pixels=50)
    if not guarded:  # the paper's hierarchy plans the same push in the same scene, until the limit
        assert record.stop == "max_actions" and record.n_actions == 4 and record.n_blocked == 0
    else:  # the guard blocks it: nothing else to do, so the episode ends at once
        assert record.stop == "no_action" and record.n_actions == 1 and record.n_blocked == 1
    assert all(action.type == "push" for action in record.actions)


def test_the_repeat_guard_blocks_a_futile_push_until_the_object_moved() -> None:
    still = np.zeros((40, 40), bool)
    still[10:20, 10:20] = True
    moved = np.roll(still, 4, axis=1)  # IoU 0.43 with ``still``
    guard = RepeatGuard(0.95)
    decision = Decision(7, "push", -1.0, 0.9, None, None, 0.0, 0.0, 0.0)
    scene = SimpleNamespace(masks={7: still})
    guard.update(decision, scene, scene)
    assert not guard.allows_push(scene, 7) and guard.allows_push(scene, 8)
    assert guard.allows_push(SimpleNamespace(masks={7: moved}), 7)
    assert guard.allows_push(scene, 7)  # the block is gone: it belonged to the scene before the move
    guard.update(decision, scene, SimpleNamespace(masks={7: moved}))
    assert guard.allows_push(SimpleNamespace(masks={7: moved}), 7)
    grasp = Decision(7, "grasp", 0.5, -1.0, None, None, 0.0, 0.0, 0.0)
    guard.update(grasp, scene, scene)  # a failed grasp nudges its object; a retry may lift it: nothing is blocked
    assert guard.allows_push(scene, 7)
    # asking counts nothing: the policy counts the blocks of the plans it decides on (n_blocked, tested above)
    assert guard.blocked == 0


def test_target_that_left_the_bin_ends_the_episode(world: World, cfg) -> None:
    world.arrange([(KINDS["tomato_soup_can"], [0.2, -0.5, 0.06], _yaw(0.0))])
    record = play(world, make_policy(cfg.setup), seed=0, max_actions=25, min_target_pixels=50)
    assert record.stop == "target_left_bin" and not record.success and record.n_actions == 0


def test_evaluation_seeds_come_from_the_chosen_split() -> None:
    seeds = evaluation_seeds(experiment_for(["command=eval", "eval.episodes=5"]))
    assert seeds == list(range(3_000_000, 3_000_005)) and {split_of(seed) for seed in seeds} == {Split.test}
    validation = evaluation_seeds(experiment_for(["command=eval", "eval.episodes=300", "eval.split=validation"]))
    assert len(set(validation)) == 300 and {split_of(seed) for seed in validation} == {Split.validation}
    assert evaluation_seeds(experiment_for(["command=eval", "eval.episodes=2", "eval.split=legacy"])) == [
        1_000_000,
        1_000_001,
    ]
    assert evaluation_seeds(experiment_for(["command=eval", "eval.seeds=[7,3]"])) == [7, 3]


def _run(tmp_path: Path, name: str, *overrides: str) -> list[dict]:
    """``evaluate`` outside Hydra writes into ./outputs of the working dir."""
    folder = tmp_path / name
    folder.mkdir(exist_ok=True)
    cfg = experiment_for(
        ["command=eval", "heap=5", "eval.progress=false", "sim.camera.width=320", "sim.camera.height=240", *overrides]
    )
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(folder)
        evaluate(cfg)
    return read_records(folder / "outputs" / "episodes.jsonl")


def test_two_workers_give_the_same_records_as_one(tmp_path: Path) -> None:
    one = _run(tmp_path, "one", "eval.episodes=4", "eval.workers=1")
    two = _run(tmp_path, "two", "eval.episodes=4", "eval.workers=2")
    assert len(one) == len(two) == 4
    by_seed = {record.seed: timing_free(record) for record in one}
    assert all(by_seed[record.seed] == timing_free(record) for record in two)
    # Every record names its configuration and the commit that wrote it (the workers' stamps too).
    from mssearch.eval.provenance import git_commit

    assert {record.git_commit for record in one + two} == {git_commit()}
    assert len({record.config_id for record in one + two}) == 1
    assert (tmp_path / "two" / "outputs" / "summary.csv").exists()


def test_one_and_two_torch_threads_give_the_same_records_of_the_learned_setup(tmp_path: Path) -> None:
    """Multi-threaded kernels sum in another order than single-threaded ones; what the networks hand on is rounded
    to a grid, so the records must not depend on the thread count."""
    options = (
        "setup='4'",
        "heap=20",
        "eval.episodes=2",
        "eval.workers=1",
        "eval.max_actions=4",
        "eval.split=validation",
    )
    one = _run(tmp_path, "one", *options, "eval.threads=1")
    two = _run(tmp_path, "two", *options, "eval.threads=2")
    assert sum(record.n_actions for record in one) >= 4  # the networks did decide something
    assert [timing_free(record) for record in one] == [timing_free(record) for record in two]


def test_episodes_run_on_eval_threads(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each worker runs its episodes on ``eval.threads`` torch threads."""
    from types import SimpleNamespace

    import torch

    import mssearch.eval.evaluator as evaluator

    seen = []

    def episode(*args: object, **kwargs: object) -> SimpleNamespace:
        seen.append(torch.get_num_threads())
        return SimpleNamespace(record=SimpleNamespace(seed=args[2], success=False), steps=[])

    monkeypatch.setattr(evaluator, "run_episode", episode)
    monkeypatch.setattr(evaluator, "make_world", lambda cfg: SimpleNamespace(close=lambda: None))
    monkeypatch.setattr(evaluator, "make_policy", lambda cfg: None)
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        runner = evaluator.EpisodeRunner(experiment_for(["command=eval", "eval.threads=3"]), tmp_path)
        records = [runner.run(seed) for seed in (5, 6)]
        assert [record.seed for record in records] == [5, 6] and seen == [3, 3]
    finally:
        torch.set_num_threads(before)


def test_resume_runs_only_missing_seeds(tmp_path: Path) -> None:
    first = _run(tmp_path, "run", "eval.episodes=2", "eval.workers=1")
    assert len(first) == 2
    records = _run(tmp_path, "run", "eval.episodes=3", "eval.workers=1")
    seeds = [record.seed for record in records]
    assert len(seeds) == 3 and len(set(seeds)) == 3
    assert timing_free(records[0]) == timing_free(first[0])


def test_a_partial_last_line_is_dropped_before_appending(tmp_path: Path) -> None:
    path = tmp_path / "episodes.jsonl"
    path.write_text(json.dumps(_record(1, 1, True, ["grasp"]).to_dict()) + "\n" + '{"seed": 2, "succ')
    with RecordWriter(path) as writer:
        writer.write(_record(3, 1, False, []))
    assert [record.seed for record in read_records(path)] == [1, 3]


def test_a_record_round_trips_and_a_foreign_one_is_named(tmp_path: Path) -> None:
    record = _record(7, 2, True, ["push", "grasp"])
    line = record.to_dict()
    assert line["schema"] == SCHEMA and "video" not in line  # unset stamps are left out of the line
    assert EpisodeRecord.from_dict(json.loads(json.dumps(line))) == record
    old = {key: value for key, value in line.items() if key not in ("schema", "split", "rebuilds")}
    old["actions"] = [{k: v for k, v in a.items() if k not in ("at_rest", "moved_m")} for a in line["actions"]]
    legacy = EpisodeRecord.from_dict(old)  # a record written before the schema field: version 0
    assert legacy.schema == 0 and legacy.split is None and legacy.actions[0].moved_m is None
    for bad, fragment in [({**line, "schema": SCHEMA + 1}, "upgrade"), ({**line, "colour": 1}, "colour")]:
        path = tmp_path / "episodes.jsonl"
        path.write_text(json.dumps(bad) + "\n")
        with pytest.raises(ConfigError, match=fragment) as error:
            read_records(path)
        assert "episodes.jsonl:1" in str(error.value)


def _action(kind: str, index: int = 0, **fields: object) -> ActionRecord:
    """An executed action of a hand-made record; planning times 10, 20, ... ms by its index."""
    values = {
        "type": kind,
        "object": "sugar_box",
        "is_target": False,
        "quality": 0.5,
        "q_grasp": 0.5,
        "q_push": 0.5,
        "planning_ms": 10.0 * (index + 1),
        "grasp_planning_ms": 10.0 * (index + 1),
        "push_planning_ms": 2.0,
        "asp_ms": 0.1,
        "execution_s": 0.5,
        "lifted": False,
        "delivered": False,
        "bin_collision": False,
        "sim_steps": 100,
        "at_rest": True,
        "moved_m": 0.01,
    }
    return ActionRecord(**{**values, **fields})


def _record(seed: int, setup: int, success: bool, actions: list[str]) -> EpisodeRecord:
    return EpisodeRecord(
        success=success,
        stop="success" if success else "no_action",
        n_actions=len(actions),
        n_decisions=len(actions),
        n_refused=0,
        n_blocked=0,
        actions=[_action(kind, i) for i, kind in enumerate(actions)],
        faults=[],
        setup=setup,
        heap=10,
        seed=seed,
        target="mug",
        outside_bin_at_start=[],
        sim_steps=100 * len(actions),
        wall_s=1.0,
        split="train",
        rebuilds=0,
    )


FIXTURE = [
    _record(1, 1, True, ["grasp"]),
    _record(2, 1, True, ["push", "push", "grasp"]),
    _record(3, 1, False, ["push"]),
    _record(4, 1, True, ["grasp"] * 18),
]


def test_success_vs_actions_by_hand() -> None:
    curves = success_vs_actions(FIXTURE)
    rates = curves.set_index("k")["success_rate"]
    assert rates[1] == 0.25 and rates[2] == 0.25 and rates[3] == 0.5 and rates[17] == 0.5 and rates[18] == 0.75
    assert rates[25] == 0.75 and list(curves["k"]) == list(range(1, 26))


def test_the_summary_counts_lifts_per_grasp_of_the_target_only() -> None:
    record = _record(9, 1, True, [])
    record.actions = [
        _action("grasp", is_target=True, lifted=False),
        _action("grasp", is_target=False, lifted=True),  # an occluder: not the target's
        _action("grasp", is_target=True, lifted=True),
        _action("push", is_target=True),
        _action("grasp", is_target=True, lifted=True),
    ]
    row = summary([record]).iloc[0]
    assert row["target_grasps"] == 3 and row["target_lifts_per_grasp"] == pytest.approx(2 / 3)


def test_summary_by_hand() -> None:
    row = summary(FIXTURE).iloc[0]
    assert row["episodes"] == 4 and row["success_rate"] == 0.75 and row["success_within_17"] == 0.5
    assert row["mean_actions_success"] == pytest.approx((1 + 3 + 18) / 3)
    assert row["std_actions_success"] == pytest.approx(pd.Series([1, 3, 18]).std(ddof=1))
    assert row["grasp_share"] == pytest.approx(20 / 23) and row["push_share"] == pytest.approx(3 / 23)
    low, high = wilson_interval(3, 4)
    assert row["ci95_low"] == pytest.approx(low) and row["ci95_high"] == pytest.approx(high)
    assert 0.30 < low < 0.31 and 0.95 < high < 0.96
    assert row["push_planning_ms_median"] == 2.0


def test_reports_are_written(tmp_path: Path) -> None:
    paths = write_reports(FIXTURE, tmp_path)
    assert all(path.stat().st_size > 0 for path in paths.values())
    assert "setup 1 heap 10" in paths["success_vs_actions.md"].read_text()


def test_setups_without_their_checkpoints_fail_in_one_line(
    capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from mssearch.cli import main
    from mssearch.policies.learned import checkpoints as shipped

    monkeypatch.setattr(shipped, "SHIPPED", tmp_path)  # an installation that ships no policies

    cases = [(setup, (), "learned_grasp.checkpoint") for setup in "1234"]  # every setup grasps with the network
    cases += [("2", ("grasp=analytic",), "push.checkpoint"), ("3", ("grasp=analytic",), "asp.checkpoint")]
    for setup, overrides, fragment in cases:
        assert main(["eval", "--setup", setup, *overrides]) == 2
        err = capsys.readouterr().err.strip()
        assert f"setup={setup}" in err and fragment in err and "\n" not in err
    missing = tmp_path / "missing.pt"
    assert main(["eval", "--setup", "2", "grasp=analytic", f"push.checkpoint={missing}"]) == 2
    err = capsys.readouterr().err.strip()
    assert str(missing) in err and "does not exist" in err and "\n" not in err


def test_policy_composition_follows_the_setup() -> None:
    policy = make_policy(experiment_for(["setup='1'"]).setup)
    assert isinstance(policy, HierarchicalPolicy) and isinstance(policy.asp, HeuristicAsp)


def test_a_recorded_episode_has_one_frame_per_decision(world: World, cfg, tmp_path: Path) -> None:
    import imageio.v2 as imageio

    from mssearch.eval.recording import write_episode

    world.arrange(
        [(KINDS["tomato_soup_can"], [0.5, 0.0, 0.1], _yaw(0.0)), (KINDS["sugar_box"], [0.6, 0.1, 0.12], _yaw(0.5))]
    )
    result = play(world, make_policy(cfg.setup), seed=0, max_actions=3, min_target_pixels=50, keep_steps=True)
    assert len(result.steps) == result.n_decisions > 0
    video, sheet = write_episode(result.steps, tmp_path, seed=0)
    reader = imageio.get_reader(video)
    assert sum(1 for _ in reader) == result.n_decisions
    assert sheet.stat().st_size > 0


def test_a_listed_seed_replays_its_episode(tmp_path: Path) -> None:
    original = _run(tmp_path, "all", "eval.episodes=2", "eval.workers=1")
    replay = _run(tmp_path, "replay", f"eval.seeds=[{original[1].seed}]", "eval.workers=1")
    assert len(replay) == 1 and timing_free(replay[0]) == timing_free(original[1])

"""The learned selection (setup 5): the pair policy acts on the best feasible (object, action) pair and has no skip;
the recorder stores what the policy saw without changing what it does; n-step transitions, the pair DQN loss and
its fit; one-line errors for bad checkpoints; the train command's artefacts and resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mssearch.cli import experiment_for, main
from mssearch.config import ConfigError
from mssearch.eval.observations import SelectionRecorder, find_parts, pair_index
from mssearch.eval.rollout import run_episode, timing_free
from mssearch.policies.hierarchy import PairSelectionPolicy
from mssearch.policies.learned.checkpoints import SELECTION_KIND
from mssearch.policies.learned.selection import LearnedSelection, selection_network
from mssearch.policies.setups import heuristic_asp, heuristic_policy
from mssearch.rl.selection import offline as selection_train
from mssearch.rl.selection.data import ExploringPolicy, collect_shard
from mssearch.sim.factory import make_world


class _Plan:
    def __init__(self, quality: float) -> None:
        self.quality = quality


class _Fixed:
    """A grasp or push policy that plans for the objects in ``feasible`` only (quality 0.5, or as ``qualities``)."""

    def __init__(self, feasible: set[int], qualities: dict[int, float] | None = None) -> None:
        self.feasible, self.qualities = feasible, qualities or {}

    def plan(self, scene: object, ooi: int) -> object:
        return _Plan(self.qualities.get(ooi, 0.5)) if ooi in self.feasible else None


class _Values:
    def __init__(self, table: dict[int, tuple[float, float]]) -> None:
        self.table = table

    def values(self, scene: object, plans: list) -> np.ndarray:
        return np.array([self.table[plan.ooi] for plan in plans])


def _pairs(grasps: set[int], pushes: set[int], values: dict[int, tuple[float, float]]) -> list[tuple[int, str]]:
    policy = PairSelectionPolicy(
        grasp_policy=_Fixed(grasps), push_policy=_Fixed(pushes), scorer=_Values(values), ranking=lambda *_: [7, 3, 5]
    )
    return [(decision.ooi, decision.action) for decision in policy.decisions(object())]


def test_the_pair_policy_tries_feasible_pairs_best_first_and_never_skips() -> None:
    values = {7: (1.0, 4.0), 3: (2.0, 9.0), 5: (9.0, 0.0)}
    # object 3 has no push, object 5 no grasp: their best values are not on offer
    assert _pairs({7, 3}, {7, 5}, values) == [(7, "push"), (3, "grasp"), (7, "grasp"), (5, "push")]
    # equal values: the ranking's order, grasp before push
    assert _pairs({7, 3}, {7}, {7: (1.0, 1.0), 3: (1.0, 0.0), 5: (0.0, 0.0)}) == [
        (7, "grasp"),
        (7, "push"),
        (3, "grasp"),
    ]
    assert _pairs(set(), set(), values) == []  # nothing feasible: no decision, the episode ends for want of action


def test_the_pair_policy_offers_only_grasps_at_or_above_its_threshold() -> None:
    values = {7: (5.0, 1.0), 3: (4.0, 2.0), 5: (3.0, 0.0)}
    grasps = _Fixed({7, 3, 5}, {7: 0.2, 3: 0.5, 5: 0.9})
    for threshold, expected in (
        (0.0, [(7, "grasp"), (3, "grasp"), (5, "grasp"), (3, "push"), (7, "push")]),
        (0.5, [(3, "grasp"), (5, "grasp"), (3, "push"), (7, "push")]),  # 7's grasp (0.2) is not on offer
    ):
        policy = PairSelectionPolicy(
            grasp_policy=grasps,
            push_policy=_Fixed({7, 3}),
            scorer=_Values(values),
            ranking=lambda *_: [7, 3, 5],
            grasp_threshold=threshold,
        )
        assert [(decision.ooi, decision.action) for decision in policy.decisions(object())] == expected


def test_the_recorder_stores_every_object_and_the_heuristic_choice_without_changing_the_episode() -> None:
    cfg = experiment_for(["heap=8", "setup.grasp=analytic"])
    world = make_world(cfg.world)
    try:
        plain = run_episode(world, heuristic_policy(cfg.setup), 4321, 8, 1, 3, 50).record
        recorder = SelectionRecorder(heuristic_asp(cfg.setup.heuristic))
        recorded = run_episode(world, heuristic_policy(cfg.setup), 4321, 8, 1, 3, 50, recorder=recorder).record
    finally:
        world.close()
    assert timing_free(recorded) == timing_free(plain)
    arrays = recorder.arrays()
    executed = arrays["chosen"] >= 0
    assert int(executed.sum()) == recorded.n_actions > 0
    # the heuristic played: the pair it executed is the one the recorder names as the heuristic's
    assert np.array_equal(arrays["chosen"][executed], arrays["heuristic"][executed])
    assert arrays["image"].shape[1:] == (arrays["present"].shape[1], 2, 40, 40)
    feasible = arrays["feasible"].reshape(len(arrays["chosen"]), -1)
    assert all(feasible[row, pair] for row, pair in enumerate(arrays["chosen"]) if pair >= 0)
    assert np.all(arrays["feasible"] <= arrays["present"][..., None])
    first = recorded.actions[0]
    q = arrays["scalars"][0, arrays["chosen"][0] // 2]
    assert np.isclose(q[2], first.q_grasp) and np.isclose(q[3], first.q_push)


def test_exploration_acts_on_a_drawn_feasible_pair_first() -> None:
    inner = PairSelectionPolicy(
        grasp_policy=_Fixed({1, 2}),
        push_policy=_Fixed({2}),
        scorer=_Values({1: (0, 0), 2: (0, 0)}),
        ranking=lambda *_: [1, 2],
    )
    drawn = [
        next(iter(ExploringPolicy(inner, 1.0, np.random.default_rng(seed)).decisions(object()))) for seed in range(40)
    ]
    assert {(d.ooi, d.action) for d in drawn} == {(1, "grasp"), (2, "grasp"), (2, "push")}
    assert next(iter(ExploringPolicy(inner, 0.0, np.random.default_rng(0)).decisions(object()))).ooi == 1


def _episode(chosen: list[int], success: list[bool], stop: str, feasible_last: bool = True) -> dict:
    rows = len(chosen)
    feasible = np.ones((rows, 2, 2), bool)
    if not feasible_last:
        feasible[-1] = False
    return {
        "chosen": np.array(chosen),
        "heuristic": np.zeros(rows, int),
        "success": np.array(success),
        "feasible": feasible,
        "record": {"stop": stop, "seed": 1},
    }


def test_n_step_returns_stop_at_terminals_and_bootstrap_where_the_behaviour_gave_up() -> None:
    gamma = 0.5
    won = selection_train.transitions(_episode([0, 1, 2], [False, False, True], "success"), gamma, 2, budget=25)
    assert [t["next"] for t in won] == [2, -1, -1]
    assert won[0]["return"] == pytest.approx(-1 - 0.5) and won[0]["discount"] == pytest.approx(0.25)
    assert won[1]["return"] == pytest.approx(-1 + 0.5 * 20) and won[1]["discount"] == 0.0
    assert won[2]["return"] == 20.0
    # the target left the bin after the second action: an end cost of -1 per action left of the budget
    lost = selection_train.transitions(_episode([0, 3], [False, False], "target_left_bin"), gamma, 3, budget=5)
    assert lost[1]["next"] == -1 and lost[1]["return"] == pytest.approx(-1 - 3)
    # the heuristic skipped every object while pairs were feasible: truncated, bootstrapped from that state
    gave_up = selection_train.transitions(_episode([0, -1], [False, False], "no_action"), gamma, 3, budget=5)
    assert gave_up[0]["next"] == 1 and gave_up[0]["return"] == -1 and gave_up[0]["discount"] == pytest.approx(0.5)
    # ... and with nothing feasible left it is a dead end, with the end cost
    dead = selection_train.transitions(_episode([0, -1], [False, False], "no_action", False), gamma, 3, budget=5)
    assert dead[0]["next"] == -1 and dead[0]["return"] == pytest.approx(-1 - 4)


def _synthetic(count: int, seed: int) -> list[dict]:
    """Two-object episodes of one step: grasping object 0 always succeeds (the target), the rest fails; the
    demonstrator pushes object 1. The returns must override the margin towards the demonstrator."""
    rng = np.random.default_rng(seed)
    episodes = []
    for index in range(count):
        image = np.zeros((1, 2, 2, 40, 40), np.float16)  # the crops say nothing here; the scalars do
        scalars = rng.uniform(-1, 1, (1, 2, 5)).astype(np.float32)
        scalars[0, :, 4] = (1.0, 0.0)  # is_target
        chosen = int(rng.integers(4))
        episodes.append(
            {
                "image": image,
                "scalars": scalars,
                "feasible": np.ones((1, 2, 2), bool),
                "present": np.ones((1, 2), bool),
                "heuristic": np.array([pair_index(1, "push")]),
                "chosen": np.array([chosen]),
                "success": np.array([chosen == 0]),
                "record": {"stop": "success" if chosen == 0 else "target_left_bin", "seed": index},
            }
        )
    return episodes


def test_the_pair_network_learns_the_returns_over_the_demonstrator_margin(tmp_path: Path) -> None:
    cfg = experiment_for(
        [
            "command=train_selection",
            "selection_train.updates=400",
            "selection_train.batch_size=16",
            "selection_train.lr=3e-3",
            "selection_train.margin_weight=0.1",
            "selection_train.log_every=100",
        ]
    )
    data = selection_train.Dataset(_synthetic(60, 0), cfg.selection_train, budget=3)
    assert len(data.held_out) == 12 and len(data.train) == 48  # seeds 0, 5, ... 55 held out
    network, history = selection_train.fit(data, cfg.selection_train, tmp_path)
    assert history["valid_loss_td"].iloc[-1] < 0.5 * history["valid_loss_td"].iloc[0]
    network.eval()
    episode = _synthetic(1, 1)[0]
    with torch.no_grad():
        values = network(torch.from_numpy(episode["image"][0]).float(), torch.from_numpy(episode["scalars"][0]))
    assert int(values.reshape(-1).argmax()) == pair_index(0, "grasp")
    assert values[0, 0] > 10 and values.reshape(-1)[1:].max() < 5
    # resuming a finished fit from its checkpoint changes nothing
    again, resumed = selection_train.fit(data, cfg.selection_train, tmp_path, str(tmp_path / "checkpoint.pt"))
    assert resumed.equals(history)
    assert all(torch.equal(a, b) for a, b in zip(network.state_dict().values(), again.state_dict().values()))


def test_a_bad_selection_checkpoint_is_a_one_line_error(tmp_path: Path, capsys, monkeypatch) -> None:
    from mssearch.policies.learned import checkpoints

    (tmp_path / "corrupt.pt").write_bytes(b"not a checkpoint")
    torch.save({"kind": "mssearch-asp-policy"}, tmp_path / "asp.pt")
    torch.save({"kind": SELECTION_KIND, "network": {"head.0.weight": torch.zeros(1)}}, tmp_path / "odd.pt")
    for name, fragment in (
        ("corrupt.pt", "not readable"),
        ("asp.pt", "is not a selection_policy.pt"),
        ("odd.pt", "does not match"),
    ):
        with pytest.raises(ConfigError) as error:
            LearnedSelection(tmp_path / name)
        assert fragment in str(error.value) and "\n" not in str(error.value)
    assert main(["eval", "--setup", "5", f"selection.checkpoint={tmp_path / 'asp.pt'}"]) == 2
    others = [f"push.checkpoint={checkpoints.shipped('push_policy.pt')}"]
    others.append(f"learned_grasp.checkpoint={checkpoints.shipped('grasp_policy.pt')}")
    monkeypatch.setattr(checkpoints, "SHIPPED", tmp_path / "none")  # an installation that ships no network
    assert main(["eval", "--setup", "5", *others]) == 2
    assert main(["train", "selection", "selection_data.behaviour=expert"]) == 2
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 3 and "selection.checkpoint" in errors[1] and "selection_data.behaviour=expert" in errors[2]


def test_the_scorer_values_every_object_at_once_on_a_grid(tmp_path: Path) -> None:
    torch.manual_seed(0)
    torch.save({"kind": SELECTION_KIND, "network": selection_network().state_dict()}, tmp_path / "net.pt")
    scorer = LearnedSelection(tmp_path / "net.pt")
    rng = np.random.default_rng(0)
    images, scalars = rng.random((3, 2, 40, 40)).astype(np.float32), rng.random((3, 5)).astype(np.float32)
    together = scorer.values_of(images, scalars)
    alone = np.concatenate([scorer.values_of(images[i : i + 1], scalars[i : i + 1]) for i in range(3)])
    assert together.shape == (3, 2) and np.array_equal(together, alone)
    assert np.all(np.round(together * 16) == together * 16)


@pytest.mark.slow
def test_a_selection_shard_resumes_and_the_same_shard_gives_the_same_data(tmp_path: Path) -> None:
    small = [
        "command=train_selection",
        "heap=5",
        "selection_data.heaps=[5]",
        "selection_data.max_actions=3",
        "setup.grasp=analytic",
    ]
    one = collect_shard(experiment_for([*small, "selection_data.episodes=1"]), tmp_path / "one")
    first = find_parts([one])
    assert len(first) == 1
    collect_shard(experiment_for([*small, "selection_data.episodes=2"]), one)
    fresh = collect_shard(experiment_for([*small, "selection_data.episodes=2"]), tmp_path / "fresh")
    parts, again = find_parts([one]), find_parts([fresh])
    assert [p.name for p in parts] == [p.name for p in again] and len(parts) == 2
    for left, right in zip(parts, again):
        with np.load(left) as a, np.load(right) as b:
            assert all(np.array_equal(a[key], b[key]) for key in a.files if key != "record")


@pytest.mark.slow
def test_train_selection_smoke_writes_every_artefact_and_setup_5_runs_an_episode(tmp_path: Path) -> None:
    run = tmp_path / "run"
    assert main(["train", "selection", "+experiment=smoke", "setup.grasp=analytic", f"hydra.run.dir={run}"]) == 0
    for name in ("selection_policy.pt", "checkpoint.pt", "metrics.csv", "learning_curve.png", "train_selection.log"):
        assert (run / name).stat().st_size > 0, name
    assert find_parts([run / "data"])
    overrides = ["eval.episodes=1", "eval.workers=1", "eval.progress=false", f"hydra.run.dir={tmp_path / 'eval'}"]
    checkpoint = f"selection.checkpoint={run / 'selection_policy.pt'}"
    assert main(["eval", "--setup", "5", "--heap", "5", "setup.grasp=analytic", checkpoint, *overrides]) == 0
    assert (tmp_path / "eval" / "episodes.jsonl").read_text().count("\n") == 1

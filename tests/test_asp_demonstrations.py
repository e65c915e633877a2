"""The ASP's demonstrations (DQfD pretraining of ``mssearch train asp``): stored episodes become the ASP's chain of
skips and actions with the env's rewards, n-step returns, exact counterfactual infeasible choices and the heuristic's
labels; pretraining learns returns over the margin; the offline run writes a policy setups 3 and 4 load."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from torchrl.data import OneHot
from torchrl.objectives import SoftUpdate

from mssearch.cli import experiment_for, main
from mssearch.eval.observations import PREFIX
from mssearch.policies.learned.asp import LearnedAsp
from mssearch.policies.setups import heuristic_asp
from mssearch.rl.asp.demonstrations import (
    GRASP,
    PUSH,
    SKIP,
    Demonstrations,
    asp_steps,
    episode_transitions,
    pretrain,
)
from mssearch.rl.asp.dqn import make_loss, make_modules


def _episode(chosen: list[int], success: list[bool], stop: str, objects: int = 3, seed: int = 1) -> dict:
    rows = len(chosen)
    feasible = np.ones((rows, objects, 2), bool)
    feasible[:, :, 0] = False  # no grasp anywhere
    return {
        "image": np.zeros((rows, objects, 2, 40, 40), np.float16),
        "scalars": np.zeros((rows, objects, 5), np.float32),
        "feasible": feasible,
        "present": np.ones((rows, objects), bool),
        "heuristic": np.zeros(rows, np.int16),
        "chosen": np.array(chosen, np.int16),
        "success": np.array(success, bool),
        "record": {"stop": stop, "seed": seed},
    }


def test_an_episode_is_the_asp_chain_of_skips_then_the_executed_action() -> None:
    # scene 0: the 2nd ranked object pushed (pair 3 = object 1, push); scene 1: the 1st grasped, and it succeeded
    chain, tail = asp_steps(_episode([3, 0], [False, True], "success"), max_steps=25)
    assert [(e["row"], e["object"], e["action"]) for e in chain] == [(0, 0, SKIP), (0, 1, PUSH), (1, 0, GRASP)]
    assert [e["reward"] for e in chain] == [-1.0, -1.0, 20.0] and chain[-1]["terminal"] and tail is None
    # every object of the last scene skipped: a chain of skips, the last terminal with the env's end cost
    chain, _ = asp_steps(_episode([2, -1], [False, False], "no_action"), max_steps=25)
    assert [e["action"] for e in chain] == [SKIP, GRASP, SKIP, SKIP, SKIP]  # pair 2: object 1, grasp
    assert chain[-1]["terminal"] and chain[-1]["reward"] == -1.0 - (25 - 5)
    # cut at the action budget: not terminal, bootstraps from the last scene's first object
    chain, tail = asp_steps(_episode([1, -1], [False, False], "max_actions"), max_steps=25)
    assert not any(e["terminal"] for e in chain) and tail == (1, 0)


def test_n_step_returns_bootstrap_n_steps_on_and_infeasible_choices_are_exact_counterfactuals() -> None:
    cfg = experiment_for(["command=train_asp", "dqn.n_step=2", "dqn.gamma=0.5"])
    items = episode_transitions(_episode([3, 0], [False, True], "success"), cfg.dqn, max_steps=25)
    chain = [item for item in items if item["reward"] > -5]
    first, second, last = chain
    assert first["at"] == (0, 0) and first["action"] == SKIP
    assert first["reward"] == -1.0 + 0.5 * -1.0 and first["next"] == (1, 0) and first["steps"] == 2
    assert second["reward"] == -1.0 + 0.5 * 20.0 and second["next"] is None  # ends at the success
    assert last["reward"] == 20.0 and last["next"] is None
    infeasible = [item for item in items if item["reward"] <= -5]
    # grasp is infeasible everywhere: one -10 per visited object, moving on to the next ranked object
    assert sorted(item["at"] for item in infeasible) == [(0, 0), (0, 1), (1, 0)]
    assert all(item["action"] == GRASP and item["steps"] == 1 for item in infeasible)
    assert {item["at"]: item["next"] for item in infeasible} == {(0, 0): (0, 1), (0, 1): (0, 2), (1, 0): (1, 1)}


def _write(folder: Path, episodes: list[dict]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for index, episode in enumerate(episodes):
        arrays = {key: value for key, value in episode.items() if key != "record"}
        np.savez(folder / f"{PREFIX}{index:05d}.npz", **arrays, record=np.array(json.dumps(episode["record"])))


def _graspable_target_episodes(count: int) -> list[dict]:
    """One scene each: the target (is_target 1, q_grasp 0.9) ranked first, grasped, success; the heuristic agrees."""
    episodes = []
    rng = np.random.default_rng(0)
    for seed in range(count):
        episode = _episode([0], [True], "success", seed=seed)
        episode["feasible"][:] = True
        episode["image"][:] = rng.uniform(0, 1, episode["image"].shape)
        episode["scalars"][0, :, 2:4] = [0.2, 0.6]
        episode["scalars"][0, 0, 2:] = [0.9, 0.6, 1.0]
        episodes.append(episode)
    return episodes


def test_pretraining_learns_the_returns_over_the_heuristic_margin(tmp_path: Path) -> None:
    _write(tmp_path / "data", _graspable_target_episodes(40))
    overrides = ["dqn.pretrain_updates=150", "dqn.batch_size=16", "dqn.lr=2e-3"]
    cfg = experiment_for(["command=train_asp", "asp.grasp_threshold=0.5", *overrides])
    data = Demonstrations([tmp_path / "data"], cfg.dqn, heuristic_asp(cfg.setup.heuristic), cfg.asp_env.max_steps)
    assert data.held_out is not None and len(data.held_out) == 8  # seeds 0, 5, ..., 35: one grasp each
    assert bool((data.train["expert"] == GRASP).all())

    class _Algorithm:  # what pretrain needs of the DQN: its modules, loss, optimizer and target updates
        modules = make_modules(OneHot(3), cfg.dqn)
        loss = make_loss(modules, cfg.dqn)
        optimizer = torch.optim.Adam(loss.parameters(), lr=cfg.dqn.lr)
        updater = SoftUpdate(loss, tau=0.05)

    history = pretrain(_Algorithm, data, cfg.dqn)
    assert len(history) == 15 and history["selected"].sum() == 1  # every 10 updates
    assert history["valid_loss_td"].min() < 0.2 * history["valid_loss_td"].iloc[0]
    batch = data.held_out
    with torch.no_grad():
        values = _Algorithm.modules["network"](batch["image"].float(), batch["scalars"])
    assert bool((values.argmax(1) == GRASP).all()) and float(values[:, GRASP].mean()) > 12


def test_train_asp_offline_writes_a_policy_that_setup_4_loads(tmp_path: Path) -> None:
    _write(tmp_path / "data", _graspable_target_episodes(10))
    run = tmp_path / "run"
    overrides = ["dqn.episodes=0", "dqn.pretrain_updates=20", f"hydra.run.dir={run}"]
    assert main(["train", "asp", f"dqn.demonstrations=[{tmp_path / 'data'}]", *overrides]) == 0
    assert (run / "pretrain_metrics.csv").read_text().count("\n") == 11  # every 2 updates
    policy = LearnedAsp(run / "asp_policy.pt")
    assert torch.load(run / "asp_policy.pt", weights_only=False)["meta"]["pretrained"]["episodes"] == 10
    assert policy.network is not None
    assert main(["train", "asp", f"dqn.demonstrations=[{tmp_path / 'none'}]", *overrides]) == 2


@pytest.mark.parametrize("stop", ["target_left_bin", "sim_fault"])
def test_a_failed_episode_ends_with_the_end_cost(stop: str) -> None:
    chain, tail = asp_steps(_episode([3], [False], stop), max_steps=10)  # a skip, then a push
    assert chain[-1]["terminal"] and chain[-1]["reward"] == -1.0 - (10 - 2) and tail is None


def test_stored_episodes_of_another_split_than_train_are_refused_by_name(tmp_path: Path) -> None:
    """Training data come from train heaps only: one validation episode among train ones stops the load, named."""
    from mssearch.config import ConfigError
    from mssearch.eval.observations import load_episodes

    episodes = [_episode([0], [True], "success", seed=seed) for seed in (3, 4)]
    _write(tmp_path / "data", episodes)
    assert len(load_episodes([tmp_path / "data"])) == 2
    _write(tmp_path / "more", [_episode([0], [True], "success", seed=2_000_007)])
    with pytest.raises(ConfigError, match=r"more/selection_00000.npz is an episode of the validation split"):
        load_episodes([tmp_path / "data", tmp_path / "more"])
    test_episode = _episode([0], [True], "success", seed=1)
    test_episode["record"]["split"] = "test"  # the record's own split wins over its seed's block
    _write(tmp_path / "stamped", [test_episode])
    with pytest.raises(ConfigError, match="test split"):
        load_episodes([tmp_path / "stamped"])

"""The action-selection env, DQN training, and the learned ASP in setups 3 and 4."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import mssearch.rl  # noqa: F401  (registers the envs)
from mssearch.cli import experiment_for, main
from mssearch.eval.records import read_records
from mssearch.rl.asp.env import INFEASIBLE_REWARD, SUCCESS_REWARD, ActionSelectionEnv, make_asp_env
from mssearch.sim.objects import builtin_kinds

KINDS = {kind.name: kind for kind in builtin_kinds()}


@pytest.fixture(scope="module")
def env():
    # The analytic planner's grasp: it refuses objects, which the infeasible-choice test needs.
    built = make_asp_env(experiment_for(["command=train_asp", "asp_env.heap=10", "grasp=analytic"]))
    yield built
    built.close()


def test_specs_pass(env: ActionSelectionEnv) -> None:
    from torchrl.envs import GymWrapper, check_env_specs

    check_env(env, skip_render_check=True)
    wrapped = GymWrapper(make_asp_env(experiment_for(["command=train_asp", "asp_env.heap=5"])))
    check_env_specs(wrapped)
    wrapped.close()


def test_the_training_env_does_not_load_the_setups_asp(tmp_path: Path) -> None:
    # Training an ASP for setup 4 must not need a trained ASP file (the agent is the ASP).
    built = make_asp_env(
        experiment_for(
            ["command=train_asp", "asp_env.heap=5", "setup.asp=learned", f"asp.checkpoint={tmp_path}/none.pt"]
        )
    )
    observation, _ = built.reset(seed=0)
    assert observation["scalars"].shape == (5,)
    built.close()


def test_is_target_flags_the_perceived_target_only(env: ActionSelectionEnv) -> None:
    for seed in range(20):
        observation, _ = env.reset(seed=seed)
        if env._scene.perception.target is not None and len(env._ranked) > 1:
            break
    else:
        pytest.fail("no heap with a visible target and another object")
    assert env._ranked[0] == env._scene.perception.target and observation["scalars"][4] == 1.0
    observation, *_ = env.step(0)  # skip: the next object, not the target
    assert observation["scalars"][4] == 0.0


def test_an_infeasible_choice_becomes_skip_and_costs_10(env: ActionSelectionEnv) -> None:
    for seed in range(20):
        observation, _ = env.reset(seed=seed)
        if observation["scalars"][2] == -1.0 and len(env._ranked) > 1:
            break
    else:
        pytest.fail("no heap with an ungraspable first object")
    first = env._ranked[0]
    _, reward, terminated, truncated, info = env.step(1)  # grasp, infeasible
    assert reward == INFEASIBLE_REWARD and not info["executed"] and not info["feasible"]
    assert env._ranked[0] != first and not terminated


def _yaw(angle: float) -> list[float]:
    return [0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]


def test_scripted_success_earns_20(env: ActionSelectionEnv) -> None:
    env.world.arrange([(KINDS["sugar_box"], [0.5, 0.05, 0.12], _yaw(0.3))])
    env.steps = env.actions = 0
    env._observe_and_rank()
    assert env._decision is not None and env._decision.q_grasp > 0
    _, reward, terminated, _, info = env.step(1)
    assert reward == SUCCESS_REWARD and terminated and info["stop"] == "success"


def _skip_everything(env: ActionSelectionEnv) -> tuple[list[float], bool, bool, dict]:
    """Reset to the heap of seed 3 and skip until the episode ends: the rewards, terminated, truncated, last info."""
    env.reset(seed=3)
    rewards, terminated, truncated = [], False, False
    while not (terminated or truncated):
        _, reward, terminated, truncated, info = env.step(0)
        rewards.append(reward)
    return rewards, terminated, truncated, info


def test_skip_costs_1_and_every_object_skipped_ends_the_episode(env: ActionSelectionEnv) -> None:
    rewards, terminated, truncated, info = _skip_everything(env)
    assert terminated and info["stop"] == "no_action" and not truncated
    assert set(rewards[:-1]) == {-1.0}
    # Giving up costs the steps left of the budget: the whole episode costs what 25 skips would.
    assert rewards[-1] == -1.0 - (env.settings.max_steps - len(rewards))
    assert sum(rewards) == -env.settings.max_steps


class _ScriptedEnv:
    """Three steps per episode: the target with a feasible grasp, the target without one, an occluder with one
    (scalars x_rel, y_rel, q_grasp, q_push, is_target); the third step ends the episode."""

    SCALARS = ([0, 0, 0.4, 0.6, 1], [0, 0, -1, 0.6, 1], [0, 0, 0.9, 0.6, 0])

    def reset(self, seed: int, options: dict) -> tuple[dict, dict]:
        self.index = 0
        return self._observation(), {}

    def step(self, action: int) -> tuple[dict, float, bool, bool, dict]:
        self.index += 1
        done = self.index == len(self.SCALARS)
        return self._observation(), -1.0, done, False, {"stop": "no_action" if done else None}

    def _observation(self) -> dict:
        return {"scalars": np.array(self.SCALARS[min(self.index, 2)], np.float32)}


@pytest.mark.parametrize("choice, rate", [(1, 1.0), (2, 0.0)])
def test_the_periodic_evaluation_measures_how_often_a_graspable_target_is_grasped(choice: int, rate: float) -> None:
    from mssearch.rl.asp.dqn import evaluate_asp

    scores = evaluate_asp(_ScriptedEnv(), lambda env, observation: choice, episodes=2)
    # Only the first step of each episode counts: the target with a feasible grasp.
    assert scores == {"success_rate": 0.0, "return": -3.0, "target_grasp_rate": rate}


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    asp = tmp_path_factory.mktemp("asp")
    push = tmp_path_factory.mktemp("push")
    assert main(["train", "asp", "+experiment=smoke", "train.progress=false", f"hydra.run.dir={asp}"]) == 0
    assert main(["train", "push", "+experiment=smoke", "train.progress=false", f"hydra.run.dir={push}"]) == 0
    return {"asp": asp, "push": push}


def test_smoke_training_writes_checkpoint_and_policy(trained: dict[str, Path]) -> None:
    checkpoint = torch.load(trained["asp"] / "checkpoint.pt", weights_only=False)
    counters = checkpoint["counters"]
    # The budget is 8 episodes (+experiment=smoke); 8 x 5 steps bounds the frames when episodes run long.
    assert (counters["episodes"] == 8 and counters["frames"] <= 40) or (
        counters["frames"] == 40 and counters["episodes"] < 8
    )
    assert counters["updates"] > 0
    assert 0.0 < checkpoint["epsilon"] < 1.0
    assert (trained["asp"] / "learning_curve.png").exists()
    # The export carries the checkpoint's weights (it is rewritten at every checkpoint), without the optimizer.
    exported = torch.load(trained["asp"] / "asp_policy.pt", weights_only=False)
    assert exported["kind"] == "mssearch-asp-policy" and "optimizer" not in exported
    for name, tensor in checkpoint["network"].items():
        assert torch.equal(exported["network"][name], tensor)
    scalars = trained["asp"] / "logs" / "asp" / "scalars"
    # One return and one length per finished episode (TorchRL's RewardSum and StepCounter), within the budget.
    returns = (scalars / "episode_return.csv").read_text().splitlines()
    lengths = [float(line.split(",")[1]) for line in (scalars / "episode_length.csv").read_text().splitlines()]
    assert len(returns) == len(lengths) == counters["episodes"]
    assert all(1 <= length <= 5 for length in lengths) and sum(lengths) <= counters["frames"]
    for name in (
        "episode_return",
        "epsilon",
        "loss",
        "eval_policy_success_rate",
        "eval_heuristic_success_rate",
        "eval_policy_target_grasp_rate",
    ):
        assert (scalars / f"{name}.csv").exists()


@pytest.mark.parametrize("setup", ["3", "4"])
def test_learned_asp_runs_setups_3_and_4(trained: dict[str, Path], tmp_path: Path, setup: str) -> None:
    assert (
        main(
            [
                "eval",
                "--setup",
                setup,
                "--heap",
                "5",
                "eval.episodes=1",
                "eval.workers=1",
                "eval.progress=false",
                f"asp.checkpoint={trained['asp'] / 'asp_policy.pt'}",
                f"push.checkpoint={trained['push'] / 'push_policy.pt'}",
                f"hydra.run.dir={tmp_path}",
            ]
        )
        == 0
    )
    record = read_records(tmp_path / "episodes.jsonl")[0]
    assert record.setup == int(setup)


def test_resume_continues_counters_and_epsilon(trained: dict[str, Path], tmp_path: Path) -> None:
    before = torch.load(trained["asp"] / "checkpoint.pt", weights_only=False)
    assert (
        main(
            [
                "train",
                "asp",
                "+experiment=smoke",
                "train.progress=false",
                "dqn.episodes=10",
                f"train.resume={trained['asp'] / 'checkpoint.pt'}",
                f"hydra.run.dir={tmp_path}",
            ]
        )
        == 0
    )
    after = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    counters = after["counters"]
    assert counters["frames"] > before["counters"]["frames"] and after["epsilon"] < before["epsilon"]
    assert counters["episodes"] == 10 or counters["frames"] == 50
    # The replay buffer holds the first run's transitions and the resumed run's: none was lost.
    assert before["replay"]["size"] == before["counters"]["frames"] and after["replay"]["size"] == counters["frames"]


def test_learned_asp_selects_the_action_of_the_highest_q_on_its_grid(
    trained: dict[str, Path], env: ActionSelectionEnv
) -> None:
    from mssearch.perception.scene import observe
    from mssearch.policies.hierarchy import ACTIONS
    from mssearch.policies.learned.asp import LearnedAsp
    from mssearch.policies.learned.numerics import ASP_VALUE_GRID, on_grid

    policy = LearnedAsp(trained["asp"] / "asp_policy.pt")
    world = env.world
    world.arrange([(KINDS["tomato_soup_can"], [0.5, 0.0, 0.08], [0.0, 0.0, 0.0, 1.0])])
    scene, ooi = observe(world, world.render(), 50), world.target
    for q_grasp, q_push in [(0.9, -1.0), (-1.0, 0.7), (0.2, 0.4)]:
        values = policy.values(scene, ooi, q_grasp, q_push)
        assert values.shape == (3,) and np.array_equal(values, on_grid(values, ASP_VALUE_GRID))
        assert policy.select(scene, ooi, q_grasp, q_push) == ACTIONS[int(np.argmax(values))]
    # With chosen Q-values: the largest wins; values within a grid step are equal and the first action wins.
    for q_values, chosen in [([1.0, 2.0, 3.01], "push"), ([1.0, 3.0, 3.0], "grasp"), ([2.0, 2.01, 1.0], "skip")]:
        policy.network = lambda image, scalars, q=q_values: torch.tensor([q], dtype=torch.float64)
        assert policy.select(scene, ooi, 0.5, 0.5) == chosen


def test_a_resumed_run_keeps_its_baselines_only_on_the_same_heaps() -> None:
    from mssearch.rl.common.loop import resumed_baselines

    measured = {"heuristic_success_rate": 0.6}
    state = {"baselines": dict(measured), "baseline_conditions": {"heap": 10, "heaps": 20, "setup": 4}}
    assert resumed_baselines(dict(state), {"heap": 10, "heaps": 20, "setup": 4}) == measured
    moved = dict(state)
    assert resumed_baselines(moved, {"heap": 20, "heaps": 20, "setup": 4}) == {}
    # the next checkpoint must not pair the old heaps' scores with the new conditions
    assert "baselines" not in moved and moved["baseline_conditions"]["heap"] == 20
    assert resumed_baselines({"baselines": dict(measured)}, {"heap": 10}) == {}  # a checkpoint from before this


def test_resume_at_another_heap_records_the_new_conditions(trained: dict[str, Path], tmp_path: Path) -> None:
    before = torch.load(trained["asp"] / "checkpoint.pt", weights_only=False)["counters"]
    assert before["baseline_conditions"]["heap"] == 5 and before["baselines"]
    overrides = ["train.progress=false", "dqn.episodes=10", "asp_env.heap=4", f"hydra.run.dir={tmp_path}"]
    resume = f"train.resume={trained['asp'] / 'checkpoint.pt'}"
    assert main(["train", "asp", "+experiment=smoke", resume, *overrides]) == 0
    after = torch.load(tmp_path / "checkpoint.pt", weights_only=False)["counters"]
    assert after["baseline_conditions"] == {"heap": 4, "heaps": 1, "setup": before["baseline_conditions"]["setup"]}
    assert after["baselines"]  # measured again on the heaps of 4

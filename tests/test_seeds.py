"""The seed splits: disjoint, and read by the code paths that their names promise."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from mssearch.rl.asp.dqn import evaluate_asp
from mssearch.rl.push.evaluation import push_rewards
from mssearch.seeds import SPLITS, Split, draw_train_seed, split_of, split_seeds


def test_the_splits_are_disjoint_blocks_large_enough_to_decide() -> None:
    for first, second in itertools.combinations(SPLITS.values(), 2):
        assert not set(range(first.start, first.stop, 997)) & set(second)
        assert first.stop <= second.start or second.stop <= first.start
    assert all(len(block) >= 200 for block in SPLITS.values())
    assert split_of(2_000_000) == Split.validation and split_of(3_999_999) == Split.test and split_of(-1) is None
    assert split_seeds("validation", 3, start=10) == [2_000_010, 2_000_011, 2_000_012]
    with pytest.raises(ValueError, match="test"):
        split_seeds(Split.test, 2, start=len(SPLITS[Split.test]) - 1)


def test_training_draws_only_train_seeds() -> None:
    rng = np.random.default_rng(0)
    assert {split_of(draw_train_seed(rng)) for _ in range(1000)} == {Split.train}


class _OneStepEnv:
    """Records the scene seed of every reset; every episode ends after one step."""

    def __init__(self) -> None:
        self.scene_seeds: list[int] = []

    def reset(self, *, seed: int, options: dict) -> tuple[dict, dict]:
        self.scene_seeds.append(options["scene_seed"])
        return {"scalars": np.zeros(5, dtype=np.float32)}, {}

    def step(self, action: object) -> tuple[dict, float, bool, bool, dict]:
        return {"scalars": np.zeros(5, dtype=np.float32)}, 0.0, True, False, {"executed": True, "stop": "max_actions"}


def test_the_periodic_evaluations_of_both_trainers_read_validation_heaps() -> None:
    push_env, asp_env = _OneStepEnv(), _OneStepEnv()
    push_rewards(push_env, lambda env, observation: np.zeros(6), 4)  # type: ignore[arg-type]
    evaluate_asp(asp_env, lambda env, observation: 0, 3)
    assert push_env.scene_seeds == split_seeds(Split.validation, 4)
    assert asp_env.scene_seeds == split_seeds(Split.validation, 3)

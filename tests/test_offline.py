"""The offline fits' shared log: the rows, the training means, the kept weights and the row marked selected."""

from __future__ import annotations

import math
import pickle

from mssearch.rl.common.offline import FitLog


def test_a_row_averages_the_training_steps_since_the_last_and_names_the_held_out_metrics() -> None:
    history = FitLog("updates")
    for value in (1.0, 2.0, 3.0):
        history.record({"loss": value})
    row = history.log(3, {"loss": 0.5}, score=lambda row: row["valid_loss"], weights=lambda: {"w": 3})
    assert row == {"updates": 3, "train_loss": 2.0, "valid_loss": 0.5}
    history.record({"loss": 7.0})
    assert history.log(4, {}, score=lambda row: row["train_loss"], weights=lambda: {"w": 4})["train_loss"] == 7.0


def test_the_best_row_is_the_lowest_score_or_the_highest_and_the_first_of_a_tie() -> None:
    for maximise, scores, kept in ((False, [3.0, 1.0, 1.0, 2.0], 2), (True, [0.2, 0.5, 0.5, 0.1], 2)):
        history = FitLog("epoch", maximise=maximise)
        for epoch, score in enumerate(scores, start=1):
            history.log(epoch, {"score": score}, score=lambda row: row["valid_score"], weights=lambda e=epoch: {"w": e})
        assert history.best_weights == {"w": kept}
        frame = history.frame()
        assert frame["selected"].tolist() == [epoch == kept for epoch in range(1, 5)]


def test_without_held_out_data_the_last_row_is_kept_and_the_log_pickles() -> None:
    history = FitLog("epoch", maximise=True)
    for epoch in (1, 2):
        history.log(epoch, {"rate": math.nan}, score=lambda row: row["valid_rate"], weights=lambda e=epoch: {"w": e})
    assert history.best_weights == {"w": 2}
    again = pickle.loads(pickle.dumps(history))  # a fit checkpoints its log and resumes it
    assert again.best_weights == {"w": 2} and [row["epoch"] for row in again.rows] == [1, 2]

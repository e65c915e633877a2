"""What the offline fits share: the logged history and the logged step whose weights are kept.

Three networks are fitted offline, to data stored before the fit: the grasp-quality network (supervised, by epoch,
``rl/grasp/supervised.py``), the ASP's DQfD pretraining (``rl/asp/demonstrations.py``) and the selection's pair
DQN (``rl/selection/offline.py``), both by update. Each trains for a while, then logs a row (the step, the mean of
each training metric since the last row, the held-out metrics) and keeps the weights of the best-scoring row so
far; the fit returns those weights, and the history marks their row ``selected``. :class:`FitLog` is that
bookkeeping, in one place; it is picklable, so a fit can checkpoint it and resume.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

log = logging.getLogger(__name__)


@dataclass
class FitLog:
    """The rows of an offline fit by ``step`` (``"epoch"``, ``"updates"``) and its best row so far: the lowest
    ``score`` (the highest with ``maximise``); a row whose score is NaN (no held-out data) replaces the best, so
    that without held-out data the last row's weights are kept."""

    step: str
    maximise: bool = False
    prefix: str = ""
    rows: list[dict[str, float]] = field(default_factory=list)
    best: dict[str, Any] | None = None
    running: list[dict[str, float]] = field(default_factory=list)

    def record(self, metrics: dict[str, float]) -> None:
        """One training step's metrics, averaged into the next row as ``train_<name>``."""
        self.running.append(metrics)

    def log(
        self,
        at: int,
        held_out: dict[str, float],
        score: Callable[[dict[str, float]], float],
        weights: Callable[[], dict[str, Any]],
        also: dict[str, float] | None = None,
    ) -> dict[str, float]:
        """Close the row of step ``at``: the training means, ``held_out`` as ``valid_<name>``, ``also`` as given;
        keep ``weights()`` when ``score(row)`` is the best so far. Returns the row."""
        row: dict[str, float] = {self.step: at}
        names = list(self.running[0]) if self.running else []
        row.update({f"train_{name}": float(np.mean([entry[name] for entry in self.running])) for name in names})
        row.update({f"valid_{name}": value for name, value in held_out.items()})
        row.update(also or {})
        self.rows.append(row)
        self.running = []
        value = float(score(row))
        if self.best is None or math.isnan(value) or self._better(value, self.best["score"]):
            self.best = {"score": value, "at": at, "weights": weights()}
        log.info("%s%s %d: %s", self.prefix, self.step, at, {k: round(v, 3) for k, v in row.items() if k != self.step})
        return row

    def _better(self, value: float, best: float) -> bool:
        return value > best if self.maximise else value < best

    @property
    def best_weights(self) -> dict[str, Any] | None:
        return None if self.best is None else self.best["weights"]

    def frame(self) -> pd.DataFrame:
        """The history, with ``selected`` marking the row whose weights were kept."""
        frame = pd.DataFrame(self.rows)
        if len(frame) and self.best is not None:
            frame["selected"] = frame[self.step] == self.best["at"]
        return frame

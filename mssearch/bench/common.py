"""What the speed suites share: a figure's row, a median timer and the seeds of the heaps they measure on."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

BENCH_SEED = 10_000  # heaps from here on, in the train split: never a validation or test heap


@dataclass
class Row:
    """One benchmark figure: what, its median value and unit, and how it was measured."""

    metric: str
    value: float
    unit: str
    detail: str = ""


def median_seconds(function: Callable[[], Any], repeats: int) -> float:
    """The median wall time of ``repeats`` calls of ``function``."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))

"""Network outputs that reach the physics or a comparison, made the same on every CPU and thread count.

A float32 forward pass differs between CPUs (SIMD kernels) and thread counts (summation order) in its last bits,
and in contact physics a last-bit difference in a push grows into another episode. So the learned plug-ins run
their networks in float64, where those differences shrink to ~1e-15, and round what they hand on (push actions,
Q-values, qualities) to a fixed grid. A value then changes only when a perturbation moves it across a grid
line: with the grids below and the 1e-6 relative weight perturbation the tests apply (which moves push actions
by ~1e-6 and Q-values by ~1e-5), that is about one value in a thousand; float64 noise between machines moves
none in practice (probability ~1e-13 per value).

The grids are coarse next to the noise and fine next to the physics: a push action's 1/64 is 2.7 mm of start
position in the 0.34 m crop and under 1 degree of direction; 1/32 cm of predicted free space; 1/16 of the
ASP's Q (rewards are whole numbers: -10, -1, +20).
"""

from __future__ import annotations

import math

import numpy as np
import torch

NETWORK_DTYPE = torch.float64
ACTION_GRID = 1.0 / 64.0
PUSH_VALUE_GRID = 1.0 / 32.0
ASP_VALUE_GRID = 1.0 / 16.0
# A quality is a function of a value on its grid; rounding it once more keeps libm's last bit out of the records.
QUALITY_GRID = 2.0**-20


def on_grid(values: np.ndarray, step: float) -> np.ndarray:
    """``values`` rounded to the nearest multiple of ``step`` (float64; halves to even, as numpy rounds)."""
    return np.round(np.asarray(values, dtype=np.float64) / step) * step


def logistic_quality(value: float) -> float:
    """A quality in [0, 1] from a value on its grid: ``1 / (1 + exp(-value))``, on ``QUALITY_GRID``."""
    return float(on_grid(1.0 / (1.0 + math.exp(-float(value))), QUALITY_GRID))

"""The seed splits: every heap the project builds comes from one of these disjoint blocks of seeds.

- ``train``: every environment reset while training (the push and action-selection envs draw from it).
- ``validation``: every choice made while developing: the periodic evaluation during training, the push env's
  evaluation heaps, model selection, thresholds, ablations, the quality rows of ``mssearch bench``.
- ``test``: reports only; the default of ``mssearch eval``. Run once per result, never to choose.
- ``legacy``: the evaluation block of earlier versions (seeds from 1,000,000). About a dozen sweeps on its first
  100 seeds steered the design, and training evaluated on it, so it is kept only to reproduce old records.

The blocks are a million seeds each, so every heap size has far more than enough heaps of each split. A heap is
a function of its seed and its size (``World.new_trial``), so the seeds of one block at heap 10 and at heap 20 are
different heaps; every split is still disjoint from every other at each heap size.
"""

from __future__ import annotations

from enum import Enum
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np


class Split(str, Enum):
    train = "train"
    validation = "validation"
    test = "test"
    legacy = "legacy"


BLOCK = 1_000_000
SPLITS: dict[Split, range] = {
    Split.train: range(0, BLOCK),
    Split.legacy: range(BLOCK, 2 * BLOCK),
    Split.validation: range(2 * BLOCK, 3 * BLOCK),
    Split.test: range(3 * BLOCK, 4 * BLOCK),
}


def split_seeds(split: Split | str, count: int, start: int = 0) -> list[int]:
    """The ``count`` seeds of ``split`` from its ``start``-th on (the fixed heaps of an evaluation)."""
    block = SPLITS[Split(split)]
    if start < 0 or start + count > len(block):
        raise ValueError(f"seeds {start}..{start + count} lie outside the {Split(split).value} split's {len(block)}")
    return list(block[start : start + count])


def split_of(seed: int) -> Split | None:
    """The split ``seed`` belongs to (None outside every block)."""
    return next((split for split, block in SPLITS.items() if seed in block), None)


def split_name(seed: int, stamped: str | None = None) -> str | None:
    """The split a record of ``seed`` belongs to: the one it was stamped with, else its seed's block (records
    written before splits existed), else None."""
    return stamped or getattr(split_of(seed), "value", None)


def draw_train_seed(rng: np.random.Generator) -> int:
    """A uniformly random training seed from ``rng``."""
    block = SPLITS[Split.train]
    return int(rng.integers(block.start, block.stop))

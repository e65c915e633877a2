"""Replay buffers saved with checkpoints: a resumed run has the transitions, order and write position it had."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from mssearch.config import ConfigError
from mssearch.rl.common.files import load_replay, prune_replays, save_replay


def _buffer(capacity: int = 8) -> TensorDictReplayBuffer:
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=4)


def _transitions(start: int, count: int) -> TensorDict:
    values = torch.arange(start, start + count, dtype=torch.float32)
    return TensorDict({"observation": values[:, None].expand(count, 3), "reward": values}, [count])


def test_a_saved_buffer_loads_with_its_contents_and_write_position(tmp_path: Path) -> None:
    saved = _buffer()
    saved.extend(_transitions(0, 11))  # wrapped: positions 0-2 overwritten by 8-10, the next write goes to 3
    entry = save_replay(saved, tmp_path, 11)
    assert entry == {"folder": "replay_11", "size": 8} and (tmp_path / "replay_11").is_dir()
    loaded = _buffer()
    assert load_replay(loaded, tmp_path / "checkpoint.pt", entry) == 8
    assert torch.equal(loaded[:8]["reward"], saved[:8]["reward"])
    saved.extend(_transitions(100, 2))
    loaded.extend(_transitions(100, 2))
    assert torch.equal(loaded[:8]["reward"], saved[:8]["reward"])
    assert loaded[:8]["reward"].tolist() == [8, 9, 10, 100, 101, 5, 6, 7]


def test_the_replay_a_checkpoint_names_survives_until_the_next_checkpoint_is_written(tmp_path: Path) -> None:
    buffer = _buffer()
    assert save_replay(buffer, tmp_path, 0) is None and not list(tmp_path.iterdir())  # nothing to save yet
    buffer.extend(_transitions(0, 3))
    first = save_replay(buffer, tmp_path, 3)
    buffer.extend(_transitions(3, 2))
    second = save_replay(buffer, tmp_path, 5)
    # Killed before the new checkpoint was written: the old checkpoint's replay is still there, whole.
    assert load_replay(_buffer(), tmp_path / "checkpoint.pt", first) == 3
    prune_replays(tmp_path, second)
    assert sorted(path.name for path in tmp_path.iterdir()) == ["replay_5"]
    assert load_replay(_buffer(), tmp_path / "checkpoint.pt", second) == 5
    assert load_replay(_buffer(), tmp_path / "checkpoint.pt", None) == 0  # an older checkpoint names none
    with pytest.raises(ConfigError, match="replay_3 is missing"):
        load_replay(_buffer(), tmp_path / "checkpoint.pt", first)
    with pytest.raises(ConfigError, match="holds 5 transitions, the checkpoint says 3"):
        load_replay(_buffer(), tmp_path / "checkpoint.pt", {"folder": "replay_5", "size": 3})

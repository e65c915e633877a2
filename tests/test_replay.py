"""Replay buffers saved with checkpoints: a resumed run has the transitions, order and write position it had."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from mssearch.config import ConfigError
from mssearch.rl.files import REPLAY, load_replay, save_replay


def _buffer(capacity: int = 8) -> TensorDictReplayBuffer:
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=4)


def _transitions(start: int, count: int) -> TensorDict:
    values = torch.arange(start, start + count, dtype=torch.float32)
    return TensorDict({"observation": values[:, None].expand(count, 3), "reward": values}, [count])


def test_a_saved_buffer_loads_with_its_contents_and_write_position(tmp_path: Path) -> None:
    saved = _buffer()
    saved.extend(_transitions(0, 11))  # wrapped: positions 0-2 overwritten by 8-10, the next write goes to 3
    assert save_replay(saved, tmp_path) == 8 and (tmp_path / REPLAY).is_dir()
    loaded = _buffer()
    assert load_replay(loaded, tmp_path / "checkpoint.pt", 8) == 8
    assert torch.equal(loaded[:8]["reward"], saved[:8]["reward"])
    saved.extend(_transitions(100, 2))
    loaded.extend(_transitions(100, 2))
    assert torch.equal(loaded[:8]["reward"], saved[:8]["reward"])
    assert loaded[:8]["reward"].tolist() == [8, 9, 10, 100, 101, 5, 6, 7]


def test_saving_again_replaces_the_copy_and_a_changed_folder_is_an_error(tmp_path: Path) -> None:
    buffer = _buffer()
    assert save_replay(buffer, tmp_path) == 0 and not (tmp_path / REPLAY).exists()  # nothing to save yet
    buffer.extend(_transitions(0, 3))
    save_replay(buffer, tmp_path)
    buffer.extend(_transitions(3, 2))
    save_replay(buffer, tmp_path)
    assert sorted(path.name for path in tmp_path.iterdir()) == [REPLAY]  # no leftover of the swap
    assert load_replay(_buffer(), tmp_path / "checkpoint.pt", 5) == 5
    assert load_replay(_buffer(), tmp_path / "elsewhere" / "checkpoint.pt", 5) == 0  # an older checkpoint: none
    with pytest.raises(ConfigError, match="holds 5 transitions, the checkpoint says 3"):
        load_replay(_buffer(), tmp_path / "checkpoint.pt", 3)

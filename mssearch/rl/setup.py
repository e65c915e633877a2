"""What both trainers set up the same way: the run's settings, the worker envs, collector, buffer and logger."""

from __future__ import annotations

import functools
import signal
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf

from mssearch.io import output_dir


class Interruption:
    """From its creation until ``restore()``, the first SIGTERM or Ctrl-C only sets ``happened``; the trainer's loop
    stops at the end of its batch and writes its final checkpoint and export as usual. A second one interrupts at
    once. (SIGTERM is what a scheduler or ``timeout`` sends. Raising inside the loop instead would land mid-update,
    where TorchRL's context managers turn a KeyboardInterrupt into unrelated errors.)"""

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self) -> None:
        self.happened = False
        self._previous = {number: signal.signal(number, self._handle) for number in self.SIGNALS}

    def _handle(self, signum: int, frame: Any) -> None:
        if self.happened:
            self.restore()
            raise KeyboardInterrupt
        self.happened = True

    def restore(self) -> None:
        for number, previous in self._previous.items():
            signal.signal(number, previous)

    def report(self, folder: Path, frames: int, checkpoint: str) -> None:
        """After the final checkpoint: say where to resume and exit with 130 (the shell's code for Ctrl-C)."""
        if self.happened:
            print(f"interrupted at step {frames}; resume with train.resume={folder / checkpoint}")
            raise SystemExit(130)


def shutdown(collector: Any, interrupted: bool) -> None:
    """Stop the collector's workers; after a Ctrl-C they may be gone already (it reaches them too)."""
    try:
        collector.shutdown()
    except Exception:
        if not interrupted:
            raise


@dataclass
class Run:
    """A training run's folder, settings, device, plain config (for worker processes) and thread count."""

    folder: Path
    train: Any
    device: torch.device
    config: dict
    threads: int
    workers: int


def resumed_baselines(state: dict, conditions: dict) -> dict[str, float]:
    """The baselines' evaluation scores that a resumed run's checkpoint holds, when they were measured under the
    same ``conditions`` (what the evaluation env's heaps depend on: heap size, number of heaps, setup); empty
    otherwise, so that they are measured again. A run resumed at another heap size would otherwise log the old
    heaps' baselines beside the new heaps' policy scores. Sets ``state["baseline_conditions"]`` for the next
    checkpoint."""
    if state.get("baseline_conditions") != conditions:
        state.pop("baselines", None)  # not saved again with the new conditions by a checkpoint before the end
    state["baseline_conditions"] = dict(conditions)
    return dict(state.get("baselines", {}))


def start_run(cfg: Any) -> Run:
    """Seed torch, fix the thread count, pick the device (``train.device=auto``: CUDA when present)."""
    train = cfg.train
    torch.manual_seed(train.seed)
    if train.threads:
        torch.set_num_threads(train.threads)
    device = (
        torch.device("cuda" if torch.cuda.is_available() else "cpu")
        if train.device == "auto"
        else torch.device(train.device)
    )
    return Run(
        output_dir(),
        train,
        device,
        OmegaConf.to_container(cfg, resolve=True),
        torch.get_num_threads(),
        max(1, train.workers),
    )


def make_collection(
    run: Run,
    make_env: Callable[..., Any],
    policy: Any,
    frames_done: int,
    total: int,
    experiment: str,
    random_warmup: bool = True,
) -> tuple[Any, Any, Any]:
    """Collector over ``run.workers`` envs (one step per env per batch), replay buffer and logger.

    The workers step in lockstep, so a batch waits for the slower one; push steps are bimodal (an executed push
    ~0.3 s, one refused at a wall ~0.02 s, a reset ~0.3 s), which is why two workers measured 5.5-7.2 steps/s
    where two independent env processes ran at 11.7 together. TorchRL's asynchronous collection (one collector
    process per env) was tried and measured slower on this 2-core machine, where the learner's updates take the
    other core: 500 steps (the last 245 with 5 updates each) took 167 s (1 worker) and 175 s (2) in lockstep,
    194 s and 183 s asynchronously.

    Worker seeds depend on the steps done, so a resumed run meets new heaps rather than the first ones again.
    With ``random_warmup`` the first ``train.init_random_steps`` steps take uniform random actions (TorchRL's
    ``init_random_frames``); without it ``policy`` acts from the first step (it may carry its own warm-up).
    """
    from torchrl.collectors import Collector
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.envs import ParallelEnv
    from torchrl.record.loggers import get_logger

    train = run.train
    env_fns = [
        functools.partial(make_env, run.config, train.seed * 1_000_003 + frames_done + index)
        for index in range(run.workers)
    ]
    env = env_fns[0] if run.workers == 1 else ParallelEnv(run.workers, env_fns)
    remaining = max(0, total - frames_done)
    collector = Collector(
        env,
        policy,
        frames_per_batch=run.workers,
        total_frames=remaining or run.workers,
        init_random_frames=max(0, train.init_random_steps - frames_done) if random_warmup else 0,
        auto_register_policy_transforms=False,
    )
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(train.buffer_size), batch_size=train.batch_size)
    logger = get_logger(train.logger, logger_name=str(run.folder / "logs"), experiment_name=experiment)
    return collector, buffer, logger

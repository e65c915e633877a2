"""What both trainers share, in the shape of TorchRL's own SAC and DQN implementations: ``make_*`` factories for
the environment, collector, replay buffer and logger, and one loop (:func:`train_loop`) that an algorithm plugs
into (:class:`Algorithm`: what to store, one update, checkpoint, evaluation).

The loop collects one step per environment worker, stores it, runs ``updates_per_step`` updates per collected
step once ``init_random_steps`` steps are in, and checkpoints and evaluates on its schedule. Episode returns and
lengths come from TorchRL's ``RewardSum`` and ``StepCounter`` transforms on every worker's env. A first SIGTERM or
Ctrl-C ends the loop after its batch with a final checkpoint (:class:`Interruption`).
"""

from __future__ import annotations

import functools
import logging
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import Compose, EnvBase, ParallelEnv, RewardSum, StepCounter, TransformedEnv
from torchrl.record.loggers import Logger, get_logger
from tqdm import tqdm

from mssearch.config import TrainConfig
from mssearch.io import output_dir
from mssearch.spec import Experiment

log = logging.getLogger(__name__)
CHECKPOINT = "checkpoint.pt"


class Interruption:
    """From its creation until ``restore()``, the first SIGTERM or Ctrl-C only sets ``happened``; the loop stops at
    the end of its batch and writes its final checkpoint and export as usual. A second one interrupts at once.
    (SIGTERM is what a scheduler or ``timeout`` sends. Raising inside the loop instead would land mid-update, where
    TorchRL's context managers turn a KeyboardInterrupt into unrelated errors.)"""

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

    def report(self, folder: Path, frames: int) -> None:
        """After the final checkpoint: say where to resume and exit with 130 (the shell's code for Ctrl-C)."""
        if self.happened:
            log.warning("interrupted at step %d; resume with train.resume=%s", frames, folder / CHECKPOINT)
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
    """A training run's folder, settings, device, experiment spec (what worker processes build their envs from;
    ``config``, its plain data, is what checkpoints and exports store) and thread count."""

    folder: Path
    train: TrainConfig
    device: torch.device
    spec: Experiment
    threads: int
    workers: int

    @property
    def config(self) -> dict:
        return self.spec.as_dict()


def start_run(spec: Experiment) -> Run:
    """Seed torch, fix the thread count, pick the device (``train.device=auto``: CUDA when present)."""
    train = spec.train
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
        spec,
        torch.get_num_threads(),
        max(1, train.workers),
    )


def resumed_baselines(state: dict, conditions: dict) -> dict[str, float]:
    """The baselines' evaluation scores that a resumed run's checkpoint holds, when they were measured under the
    same ``conditions`` (what the evaluation heaps depend on: heap size, number of heaps, setup); empty otherwise,
    so that they are measured again. Sets ``state["baseline_conditions"]`` for the next checkpoint."""
    if state.get("baseline_conditions") != conditions:
        state.pop("baselines", None)  # not saved again with the new conditions by a checkpoint before the end
    state["baseline_conditions"] = dict(conditions)
    return dict(state.get("baselines", {}))


def make_environment(env: EnvBase, seed: int | None = None) -> TransformedEnv:
    """A worker's TorchRL env with the episode statistics the loop logs: ``step_count`` and ``episode_reward``."""
    transformed = TransformedEnv(env, Compose(StepCounter(), RewardSum()))
    if seed is not None:
        transformed.set_seed(seed)
    return transformed


def make_collector(
    run: Run,
    make_env: Callable[[Experiment, int], EnvBase],
    policy: Any,
    frames_done: int,
    total: int,
    init_random_steps: int,
) -> Collector:
    """A collector over ``run.workers`` envs, one step per env per batch.

    The workers step in lockstep, so a batch waits for the slower one; on this 2-core machine the learner takes
    the other core, and TorchRL's asynchronous collection measured slower (docs/design.md). Worker seeds depend
    on the steps done, so a resumed run meets new heaps rather than the first ones again. The first
    ``init_random_steps`` steps take uniform random actions (TorchRL's ``init_random_frames``).
    """
    env_fns = [
        functools.partial(make_env, run.spec, run.train.seed * 1_000_003 + frames_done + index)
        for index in range(run.workers)
    ]
    env = env_fns[0]() if run.workers == 1 else ParallelEnv(run.workers, env_fns)
    remaining = max(0, total - frames_done)
    return Collector(
        env,
        policy,
        frames_per_batch=run.workers,
        total_frames=remaining or run.workers,
        init_random_frames=max(0, init_random_steps - frames_done),
        auto_register_policy_transforms=False,
    )


def make_replay_buffer(size: int, batch_size: int, transform: Any = None) -> TensorDictReplayBuffer:
    """A replay buffer of ``size`` transitions in memory, sampled ``batch_size`` at a time through ``transform``
    (a data augmentation, or None)."""
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(size), batch_size=batch_size)
    if transform is not None:
        buffer.append_transform(transform)
    return buffer


def make_logger(run: Run, experiment: str) -> Logger:
    """TorchRL's logger ``train.logger`` (csv, tensorboard, ...) writing under ``<run>/logs/<experiment>``."""
    return get_logger(run.train.logger, logger_name=str(run.folder / "logs"), experiment_name=experiment)


@dataclass
class Schedule:
    """When the loop updates, checkpoints, evaluates and stops: ``total`` steps at most, ``episodes`` episodes at
    most (None: steps only), and whether the final policy is evaluated once more at the end."""

    total: int
    init_random_steps: int
    updates_per_step: int
    batch_size: int
    checkpoint_every: int
    eval_every: int
    episodes: int | None = None
    evaluate_at_end: bool = False


class Algorithm(Protocol):
    """What an algorithm adds to the loop."""

    def store(self, batch: TensorDictBase) -> TensorDictBase:
        """The collected transitions to store (e.g. the executed action in place of the policy's)."""
        ...

    def update(self, sample: TensorDictBase) -> dict[str, float]:
        """One gradient update on a sampled batch; its loss values."""
        ...

    def collected(self, steps: int) -> dict[str, float]:
        """After each batch of ``steps`` steps (an exploration schedule); values to log."""
        ...

    def save(self, state: dict) -> None:
        """Checkpoint (model, optimizer, replay buffer, counters) and export."""
        ...

    def evaluate(self, state: dict) -> dict[str, float]:
        """The periodic evaluation's scores."""
        ...


def train_loop(
    run: Run,
    collector: Collector,
    buffer: TensorDictReplayBuffer,
    logger: Logger,
    algorithm: Algorithm,
    state: dict,
    schedule: Schedule,
    name: str,
) -> None:
    """Run the loop of the module docstring until the schedule's budget or an interruption; ``state`` holds the
    counters (``frames``, ``updates``, ``episodes``), which a checkpoint saves and a resumed run starts from. Ends
    with a final checkpoint; an interrupted run then exits 130 (:meth:`Interruption.report`)."""
    remaining = max(0, schedule.total - state["frames"])
    if schedule.episodes is not None and state["episodes"] >= schedule.episodes:
        remaining = 0
    progress = tqdm(
        total=schedule.total, initial=state["frames"], unit="step", desc=name, disable=not run.train.progress
    )
    returns: list[float] = []
    next_checkpoint = state["frames"] + schedule.checkpoint_every
    next_eval = state["frames"] + schedule.eval_every
    evaluated = state["frames"]
    clock, start_frames = time.perf_counter(), state["frames"]

    def evaluate() -> None:
        nonlocal evaluated
        scores = algorithm.evaluate(state)
        for key, value in scores.items():
            logger.log_scalar(f"eval_{key}", value, step=state["frames"])
        log.info("step %d: %s", state["frames"], ", ".join(f"{key} {value:+.3f}" for key, value in scores.items()))
        evaluated = state["frames"]

    interruption = Interruption()  # from here SIGTERM or Ctrl-C ends the loop after its batch
    try:
        for batch in collector if remaining else []:
            if state["frames"] == start_frames:
                torch.set_num_threads(run.threads)  # the workers have started now
            batch = algorithm.store(batch.reshape(-1))
            buffer.extend(batch.cpu())
            state["frames"] += batch.numel()
            done = batch.get(("next", "done")).reshape(-1)
            for episode_return, length in zip(
                batch.get(("next", "episode_reward")).reshape(-1)[done].tolist(),
                batch.get(("next", "step_count")).reshape(-1)[done].tolist(),
            ):
                returns.append(episode_return)
                logger.log_scalar("episode_return", episode_return, step=state["frames"])
                logger.log_scalar("episode_length", length, step=state["frames"])
                state["episodes"] += 1
            metrics = algorithm.collected(batch.numel())
            if state["frames"] >= schedule.init_random_steps and len(buffer) >= schedule.batch_size:
                for _ in range(schedule.updates_per_step * batch.numel()):
                    metrics.update(algorithm.update(buffer.sample().to(run.device)))
                    state["updates"] += 1
                collector.update_policy_weights_()
            metrics["reward"] = float(batch.get(("next", "reward")).mean())
            for key, value in metrics.items():
                logger.log_scalar(key, value, step=state["frames"])
            progress.update(batch.numel())
            rate = (state["frames"] - start_frames) / (time.perf_counter() - clock)
            progress.set_postfix(
                episodes=state["episodes"],
                ret=f"{sum(returns[-20:]) / len(returns[-20:]):+.2f}" if returns else "-",
                steps_s=f"{rate:.2f}",
            )
            if state["frames"] >= next_checkpoint:
                algorithm.save(state)
                next_checkpoint += schedule.checkpoint_every
            if state["frames"] >= next_eval:
                evaluate()
                next_eval += schedule.eval_every
            finished = schedule.episodes is not None and state["episodes"] >= schedule.episodes
            if finished or interruption.happened:
                break
        if schedule.evaluate_at_end and state["frames"] > evaluated and not interruption.happened:
            evaluate()
    except Exception:
        if not interruption.happened:  # after Ctrl-C a worker may fail first (it gets the signal too)
            raise
    finally:
        interruption.restore()
        progress.close()
        shutdown(collector, interruption.happened)
    algorithm.save(state)
    interruption.report(run.folder, state["frames"])
    log.info("trained %d steps, %d updates; checkpoint and policy in %s", state["frames"], state["updates"], run.folder)

"""``mssearch eval``: rollouts on the fixed heaps of a seed split, split up front over spawn-started workers.

Each worker owns one world and one hierarchical policy, runs its share of the seeds and sends every finished
record to the parent, which appends it to ``episodes.jsonl`` at once (flushed and fsynced). Running again into
the same output dir resumes: seeds that already have a record are not run again. Episodes are a function of
their seed alone (each trial rebuilds the world), so the records do not depend on the number of workers.

The heaps are the first ``eval.episodes`` seeds of ``eval.split`` (``mssearch/seeds.py``): ``test`` by default,
``validation`` for every choice made while developing. Training draws from the ``train`` split, disjoint from both.
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from collections.abc import Iterator
from pathlib import Path
from queue import Empty
from typing import Any

from omegaconf import OmegaConf
from tqdm import tqdm

from mssearch.config import Config, ConfigError
from mssearch.eval.provenance import (
    comparable_config,
    differing_keys,
    git_commit,
    provenance,
    read_provenance,
    write_provenance,
)
from mssearch.eval.provenance import config_id as provenance_id
from mssearch.eval.records import RECORDS, RecordWriter, finished_seeds, read_records
from mssearch.eval.report import write_reports
from mssearch.eval.rollout import run_episode
from mssearch.io import output_dir
from mssearch.seeds import split_seeds


def evaluation_seeds(cfg: Any) -> list[int]:
    """``eval.seeds`` when given, else the first ``eval.episodes`` seeds of the split ``eval.split``."""
    if cfg.eval.seeds:
        return [int(seed) for seed in cfg.eval.seeds]
    return split_seeds(cfg.eval.split, cfg.eval.episodes)


def split(seeds: list[int], workers: int) -> list[list[int]]:
    """Seeds dealt round-robin into ``workers`` lists, up front (short episodes cannot starve long ones)."""
    return [seeds[index::workers] for index in range(workers) if seeds[index::workers]]


def recorded_seeds(cfg: Any) -> set[int]:
    """The first ``eval.record`` evaluation seeds: their episodes get a video and a contact sheet."""
    return set(evaluation_seeds(cfg)[: cfg.eval.record])


def _episodes(cfg: Any, seeds: list[int], folder: Path) -> Iterator[dict]:
    """Run ``seeds`` in one world; yield each record as its episode ends."""
    import torch

    from mssearch.eval.recording import write_episode
    from mssearch.policies.hierarchy import make_policy
    from mssearch.sim.factory import make_world

    # eval.threads torch threads per worker (one core each by default: eval.workers counts cores). The records do
    # not depend on it: what a network hands to the physics is rounded to a grid (mssearch/policies/numerics.py).
    threads = torch.get_num_threads()
    torch.set_num_threads(cfg.eval.threads)
    world = make_world(cfg)
    policy = make_policy(cfg)
    recorded = recorded_seeds(cfg)
    config_id = provenance_id(comparable_config(cfg))
    commit = git_commit()  # on every record too: provenance.json holds the commit of the latest (resumed) run only
    try:
        for seed in seeds:
            result = run_episode(
                world,
                policy,
                seed,
                cfg.heap,
                cfg.setup.id,
                cfg.eval.max_actions,
                cfg.perception.min_target_pixels,
                keep_steps=seed in recorded,
            )
            result.record["config_id"] = config_id
            result.record["git_commit"] = commit
            if seed in recorded:
                video, sheet = write_episode(result.steps, folder / "videos", seed)
                result.record["video"] = str(video.relative_to(folder))
                result.record["contact_sheet"] = str(sheet.relative_to(folder))
            yield result.record
    finally:
        world.close()
        torch.set_num_threads(threads)


def _worker(config: dict, seeds: list[int], folder: str, queue: Any) -> None:
    """A spawned worker: rebuild the typed config, run the seeds, send ('record', r), then ('done', None); a
    user's mistake as ('usage', its line), anything else as ('error', its traceback)."""
    try:
        cfg = OmegaConf.merge(OmegaConf.structured(Config), config)
        for record in _episodes(cfg, seeds, Path(folder)):
            queue.put(("record", record))
        queue.put(("done", None))
    except ConfigError as error:  # the parent raises it again: one line, exit 2
        queue.put(("usage", str(error)))
    except BaseException:  # report, do not die silently: the parent prints it and stops
        queue.put(("error", traceback.format_exc()))


def available_cores() -> int:
    """The cores this process may use (a SLURM allocation or a CPU mask included)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def concurrent_jobs() -> int:
    """How many sweep jobs share this machine's cores: the joblib launcher's ``n_jobs`` (-1: one per core),
    the local submitit launcher's jobs (one per core at most); 1 for a single run or a cluster job, which has
    its own allocation."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return 1
    hydra_cfg = HydraConfig.get()
    if str(hydra_cfg.mode) != "RunMode.MULTIRUN":
        return 1
    launcher = hydra_cfg.launcher
    target = str(launcher.get("_target_", ""))
    if "joblib" in target.lower():
        jobs = int(launcher.get("n_jobs", -1) or -1)
        return available_cores() if jobs < 0 else max(1, jobs)
    if "LocalLauncher" in target and "submitit" in target:
        return available_cores()
    return 1


def default_workers(cfg: Any) -> int:
    """``eval.workers``, or (0) this job's share of the cores."""
    return int(cfg.eval.workers) or max(1, available_cores() // concurrent_jobs())


def check_folder(folder: Path, stamp: dict, records: list[dict] | None = None) -> None:
    """Refuse to add records of one configuration to a folder holding records (``records``, read when not
    given) of another."""
    previous = read_provenance(folder)
    records = read_records(folder / RECORDS) if records is None else records
    ids = {record.get("config_id") for record in records}
    if previous is not None and records and previous["config_id"] != stamp["config_id"]:
        keys = differing_keys([previous["config"], stamp["config"]], ignore=())
        raise ConfigError(
            f"{folder} holds {len(records)} episodes of another configuration (differs in: "
            f"{', '.join(keys) or 'checkpoint files'}); give a new hydra.run.dir / hydra.sweep.dir"
        )
    if records and ids != {stamp["config_id"]} and previous is None:
        raise ConfigError(
            f"{folder} holds {len(records)} episodes without a recorded configuration; give a new hydra.run.dir"
        )


def evaluate(cfg: Any, folder: Path | None = None) -> Path:
    """Run the missing episodes of ``cfg`` into ``folder`` (default: the run dir), then write the reports."""
    from mssearch.policies.hierarchy import make_policy

    make_policy(cfg)  # fail now, in one line, if the setup's components do not exist
    folder = Path(folder) if folder is not None else output_dir()
    folder.mkdir(parents=True, exist_ok=True)
    stamp = provenance(cfg)
    path = folder / RECORDS
    existing = read_records(path)
    check_folder(folder, stamp, existing)
    write_provenance(folder, stamp)
    done = finished_seeds(existing)
    todo = [seed for seed in evaluation_seeds(cfg) if seed not in done]
    workers = min(default_workers(cfg), max(1, len(todo)))
    progress = tqdm(
        total=len(todo), desc=f"setup {cfg.setup.id} heap {cfg.heap}", disable=not cfg.eval.progress, unit="episode"
    )
    successes = 0
    with RecordWriter(path) as writer:
        if workers <= 1:
            for record in _episodes(cfg, todo, folder):
                writer.write(record)
                successes += record["success"]
                progress.update()
                progress.set_postfix(success=f"{successes}/{progress.n}")
        elif todo:
            successes = _run_pool(cfg, todo, workers, folder, writer, progress)
    progress.close()
    wanted = set(evaluation_seeds(cfg))
    records = [record for record in read_records(path) if record["seed"] in wanted]
    if records:
        write_reports(records, folder)
        total = sum(r["success"] for r in records)
        print(
            f"setup {cfg.setup.id} heap {cfg.heap}: {total}/{len(records)} succeeded; records and reports in {folder}"
        )
    return folder


def _run_pool(cfg: Any, todo: list[int], workers: int, folder: Path, writer: RecordWriter, progress: tqdm) -> int:
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    config = OmegaConf.to_container(cfg, resolve=True)
    processes = [
        context.Process(target=_worker, args=(config, chunk, str(folder), queue), daemon=True)
        for chunk in split(todo, workers)
    ]
    for process in processes:
        process.start()
    running, successes = len(processes), 0
    try:
        while running:
            try:
                kind, payload = queue.get(timeout=10)
            except Empty:
                if not any(process.is_alive() for process in processes):
                    raise RuntimeError("every evaluation worker exited before finishing its seeds") from None
                continue
            if kind == "record":
                writer.write(payload)
                successes += payload["success"]
                progress.update()
                progress.set_postfix(success=f"{successes}/{progress.n}")
            elif kind == "done":
                running -= 1
            elif kind == "usage":
                raise ConfigError(payload)
            else:
                raise RuntimeError(f"an evaluation worker failed:\n{payload}")
    finally:
        for process in processes:
            process.join(timeout=5)
            if process.is_alive():
                process.terminate()
    return successes

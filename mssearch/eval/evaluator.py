"""``mssearch eval``: rollouts on the fixed heaps of a seed split, over a pool of spawn-started worker processes.

Each worker owns one world and one hierarchical policy (:class:`EpisodeRunner`, built once per process) and runs
the seeds it is handed; the parent appends every finished record to ``episodes.jsonl`` at once (flushed and
fsynced). Running again into the same output dir resumes: seeds that already have a record are not run again.
Episodes are a function of their seed alone (each trial rebuilds the world), so the records do not depend on the
number of workers.

The heaps are the first ``eval.episodes`` seeds of ``eval.split`` (``mssearch/seeds.py``): ``test`` by default,
``validation`` for every choice made while developing. Training draws from the ``train`` split, disjoint from both.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import torch
from tqdm import tqdm

from mssearch.config import ConfigError
from mssearch.eval.observations import PREFIX, SelectionRecorder, write_part
from mssearch.eval.oracle import GraspOracle, Judge, write_oracle
from mssearch.eval.provenance import (
    comparable_config,
    differing_keys,
    git_commit,
    provenance,
    read_provenance,
    write_provenance,
)
from mssearch.eval.provenance import config_id as provenance_id
from mssearch.eval.recording import write_episode
from mssearch.eval.records import RECORDS, EpisodeRecord, RecordWriter, finished_seeds, read_records
from mssearch.eval.report import write_reports
from mssearch.eval.rollout import Recorders, run_episode
from mssearch.io import output_dir
from mssearch.policies.setups import (
    check_checkpoints,
    heuristic_asp,
    make_component,
    make_policy,
    own_grasp_threshold,
)
from mssearch.sim.factory import make_world
from mssearch.spec import Experiment

log = logging.getLogger(__name__)


def evaluation_seeds(spec: Experiment) -> list[int]:
    """The experiment's heaps: ``eval.seeds`` when given, else the first ``eval.episodes`` seeds of the split
    ``eval.split`` (resolved by the command line into ``spec.seeds``)."""
    return list(spec.seeds)


def recorded_seeds(spec: Experiment) -> set[int]:
    """The first ``eval.record`` evaluation seeds: their episodes get a video and a contact sheet."""
    return set(spec.seeds[: spec.eval.record])


class EpisodeRunner:
    """One world and one hierarchical policy that run episodes of an experiment by seed, stamped with its config
    id and the git commit (on every record: ``provenance.json`` holds the commit of the latest, resumed run only)."""

    def __init__(self, spec: Experiment, folder: Path) -> None:
        self.spec, self.folder = spec, folder
        # eval.threads torch threads per worker (one core each by default: eval.workers counts cores). The records
        # do not depend on it: what a network hands to the physics is rounded to a grid (policies/learned/numerics).
        torch.set_num_threads(spec.eval.threads)
        self.world = make_world(spec.world)
        self.policy = make_policy(spec.setup)
        self.recorded = recorded_seeds(spec)
        self.heuristic = heuristic_asp(spec.setup.heuristic)
        self.config_id = provenance_id(comparable_config(spec))
        self.commit = git_commit()
        self.oracle: GraspOracle | None = None
        if spec.judges:
            judges = [Judge(name, make_component(judge), own_grasp_threshold(judge)) for name, judge in spec.judges]
            self.oracle = GraspOracle(make_world(spec.world), judges, spec.setup.section("grasp"), spec.eval.oracle)

    def run(self, seed: int) -> EpisodeRecord:
        spec = self.spec
        keep = seed in self.recorded
        selection = SelectionRecorder(self.heuristic) if spec.eval.observations else None
        if self.oracle is not None:
            self.oracle.begin(seed, spec.heap, spec.setup.id)
        recorders = [recorder for recorder in (selection, self.oracle) if recorder is not None]
        result = run_episode(
            self.world,
            self.policy,
            seed,
            spec.heap,
            spec.setup.id,
            spec.eval.max_actions,
            spec.world.min_target_pixels,
            keep_steps=keep,
            recorder=Recorders(recorders) if recorders else None,
        )
        if selection is not None:
            write_part(self.folder / "observations" / f"{PREFIX}seed{seed}.npz", selection, result.record)
        if self.oracle is not None:
            write_oracle(self.folder, seed, self.oracle.rows)
        result.record.config_id = self.config_id
        result.record.git_commit = self.commit
        if keep:
            video, sheet = write_episode(result.steps, self.folder / "videos", seed)
            result.record.video = str(video.relative_to(self.folder))
            result.record.contact_sheet = str(sheet.relative_to(self.folder))
        return result.record

    def close(self) -> None:
        self.world.close()
        if self.oracle is not None:
            self.oracle.close()


_RUNNER: EpisodeRunner | None = None  # a pool worker's own, built by its first task


def _run_seed(spec: Experiment, folder: str, seed: int) -> EpisodeRecord:
    """A pool worker's task: the episode of ``seed``, in the worker's one world (built on its first task, so that
    a user's mistake found then, a URDF that does not load, reaches the parent as the task's ConfigError)."""
    global _RUNNER
    if _RUNNER is None:
        _RUNNER = EpisodeRunner(spec, Path(folder))
    return _RUNNER.run(seed)


def available_cores() -> int:
    """The cores this process may use (a SLURM allocation or a CPU mask included)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def concurrent_jobs() -> int:
    """How many sweep jobs share this machine's cores: a multirun launcher's ``n_jobs`` (joblib; -1: one per
    core), else one per ``cpus_per_task`` cores (submitit; a SLURM job has its own allocation, which
    :func:`available_cores` counts); 1 for a single run."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized() or str(HydraConfig.get().mode) != "RunMode.MULTIRUN":
        return 1
    launcher = HydraConfig.get().launcher
    if launcher.get("n_jobs") is not None:
        jobs = int(launcher.n_jobs)
        return available_cores() if jobs < 0 else max(1, jobs)
    if launcher.get("cpus_per_task"):
        return max(1, available_cores() // int(launcher.cpus_per_task))
    return 1


def default_workers(spec: Experiment) -> int:
    """``eval.workers``, or (0) this job's share of the cores."""
    return int(spec.eval.workers) or max(1, available_cores() // concurrent_jobs())


def check_folder(folder: Path, stamp: dict, records: list[EpisodeRecord] | None = None) -> None:
    """Refuse to add records of one configuration to a folder holding records (``records``, read when not
    given) of another."""
    previous = read_provenance(folder)
    records = read_records(folder / RECORDS) if records is None else records
    ids = {record.config_id for record in records}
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


def evaluate(spec: Experiment, folder: Path | None = None) -> Path:
    """Run the missing episodes of ``spec`` into ``folder`` (default: the run dir), then write the reports."""
    check_checkpoints(spec.setup)  # fail now, in one line, if a checkpoint the setup needs is missing or wrong
    folder = Path(folder) if folder is not None else output_dir()
    folder.mkdir(parents=True, exist_ok=True)
    stamp = provenance(spec)
    path = folder / RECORDS
    existing = read_records(path)
    check_folder(folder, stamp, existing)
    write_provenance(folder, stamp)
    done = finished_seeds(existing)
    todo = [seed for seed in evaluation_seeds(spec) if seed not in done]
    workers = min(default_workers(spec), max(1, len(todo)))
    progress = tqdm(
        total=len(todo), desc=f"setup {spec.setup.id} heap {spec.heap}", disable=not spec.eval.progress, unit="episode"
    )
    successes = 0
    with RecordWriter(path) as writer:

        def write(record: EpisodeRecord) -> None:
            nonlocal successes
            writer.write(record)
            successes += record.success
            progress.update()
            progress.set_postfix(success=f"{successes}/{progress.n}")

        if workers <= 1 and todo:
            threads = torch.get_num_threads()
            runner = EpisodeRunner(spec, folder)
            try:
                for seed in todo:
                    write(runner.run(seed))
            finally:
                runner.close()
                torch.set_num_threads(threads)
        elif todo:
            _run_pool(spec, todo, workers, folder, write)
    progress.close()
    wanted = set(evaluation_seeds(spec))
    records = [record for record in read_records(path) if record.seed in wanted]
    if records:
        write_reports(records, folder)
        total = sum(record.success for record in records)
        log.info(
            "setup %s heap %s: %d/%d succeeded; records and reports in %s",
            spec.setup.id,
            spec.heap,
            total,
            len(records),
            folder,
        )
    return folder


def _run_pool(
    spec: Experiment, todo: list[int], workers: int, folder: Path, write: Callable[[EpisodeRecord], None]
) -> None:
    """Run ``todo`` on ``workers`` spawned processes, one seed per task (a long episode does not hold up the
    seeds behind it), and ``write`` each record as it arrives; a worker's ConfigError is raised here again."""
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, context) as pool:
        pending = {pool.submit(_run_seed, spec, str(folder), seed) for seed in todo}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    write(future.result())
        except BaseException:
            for future in pending:
                future.cancel()
            raise

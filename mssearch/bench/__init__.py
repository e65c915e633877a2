"""``mssearch bench SUITE``: speed figures, printed as a table and saved as JSON in the run dir.

Suites: ``sim`` (heaps, rendering, physics, primitives; ``sim.py``), ``policies`` (planning ms, episodes per hour;
``policies.py``), ``push``, ``asp`` and ``grasp`` (training envs, updates, learned plug-ins, grasp labels;
``training.py``), ``sweep`` (the 8-cell benchmark sweep; ``sweep.py``), ``profile`` (where an episode's time goes, per
setup; ``profile.py``). Quality experiments are scripts
(``scripts/``), not suites.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from mssearch.bench.common import Row
from mssearch.bench.policies import bench_policies
from mssearch.bench.profile import bench_profile
from mssearch.bench.sim import bench_sim
from mssearch.bench.sweep import bench_sweep
from mssearch.bench.training import bench_asp, bench_grasp, bench_push, bench_selection
from mssearch.io import atomic_write_text, output_dir
from mssearch.spec import Experiment

log = logging.getLogger(__name__)

SUITES: dict[str, Callable[[Experiment], list[Row]]] = {
    "sim": bench_sim,
    "policies": bench_policies,
    "push": bench_push,
    "asp": bench_asp,
    "grasp": bench_grasp,
    "selection": bench_selection,
    "sweep": bench_sweep,
    "profile": bench_profile,
}


def bench(spec: Experiment) -> Path:
    """Run the suite ``bench.suite``, print a table and write ``bench.output`` (JSON) into the run dir."""
    rows = SUITES[spec.bench.suite](spec)
    table = pd.DataFrame([row.__dict__ for row in rows])
    with pd.option_context("display.max_colwidth", 80, "display.width", 200):
        print(table.to_string(index=False, float_format=lambda value: f"{value:.4g}"))
    path = output_dir() / spec.bench.output
    atomic_write_text(path, json.dumps([row.__dict__ for row in rows], indent=2))
    log.info("wrote %s", path)
    return path

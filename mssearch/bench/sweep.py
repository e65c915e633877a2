"""Suite ``sweep``: the paper's benchmark sweep (setups 1-4 x heaps 10 and 20) run as a user runs it,
``mssearch eval -m ...`` with ``bench.sweep_launcher``, ``bench.sweep_episodes`` episodes per job (heaps of the
validation split, the shipped policies); episodes per hour and the projected wall time of the full 8 x 100 sweep.
The sweep's merged report is kept in the bench run dir (``sweep/report``)."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np

from mssearch.bench.common import Row
from mssearch.eval.records import RECORDS, read_records
from mssearch.io import output_dir
from mssearch.spec import Experiment


def bench_sweep(spec: Experiment) -> list[Row]:
    """The ``sweep`` suite; see the module docstring."""
    folder = output_dir() / "sweep"
    episodes = spec.bench.sweep_episodes
    launcher = [] if spec.bench.sweep_launcher == "basic" else [f"hydra/launcher={spec.bench.sweep_launcher}"]
    command = [
        sys.executable,
        "-m",
        "mssearch.cli",
        "eval",
        "-m",
        "setup=1,2,3,4",
        "heap=10,20",
        f"eval.episodes={episodes}",
        "eval.split=validation",
        "eval.progress=false",
        *launcher,
        f"hydra.sweep.dir={folder}",
    ]
    start = time.perf_counter()
    result = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if result.returncode != 0:
        raise RuntimeError(f"the benchmark sweep failed:\n{result.stderr[-2000:]}")
    files = list(folder.glob(f"*/{RECORDS}"))
    records = [record for path in files for record in read_records(path)]
    per_hour = 3600.0 * len(records) / seconds
    jobs = len(files)
    detail = f"{jobs} jobs x {episodes} episodes, launcher {spec.bench.sweep_launcher}, start-up included"
    rows = [
        Row("sweep episodes per hour, setups 1-4 x heaps 10/20", per_hour, "episodes/h", detail),
        Row("sweep wall time, measured", seconds / 60.0, "min", f"{len(records)} episodes"),
        Row(
            "full 8 x 100 sweep, projected wall time",
            800.0 / per_hour * 60.0,
            "min",
            "target <= 45 min on the 2-core machine",
        ),
    ]
    for setup in (1, 2, 3, 4):
        for heap in (10, 20):
            mine = [r for r in records if r.setup == setup and r.heap == heap]
            if mine:
                rows.append(
                    Row(
                        f"setup {setup}, heap {heap}: wall s per episode",
                        float(np.mean([r.wall_s for r in mine])),
                        "s",
                        f"{sum(r.success for r in mine)}/{len(mine)} succeeded",
                    )
                )
    return rows

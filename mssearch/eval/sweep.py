"""The merged report as a command (``mssearch report PATH...``) and at the end of every ``mssearch eval -m`` sweep.

:class:`SweepReport` is a Hydra callback (``hydra.callbacks`` in ``conf/config.yaml``): when a multirun of
``eval`` ends, whatever the launcher (basic, joblib, submitit), it merges the sweep's records into
``<sweep dir>/report``. Running the same sweep again (same ``hydra.sweep.dir``) resumes each job's records
and rewrites the report.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from mssearch.config import ConfigError
from mssearch.eval.merged import build_report
from mssearch.io import output_dir
from mssearch.spec import Experiment

log = logging.getLogger(__name__)


def report(spec: Experiment) -> Path:
    """``mssearch report``: the report of ``report.paths`` in the run dir."""
    path = build_report(list(spec.report.paths), output_dir())
    log.info("report: %s", path)
    return path


class SweepReport(Callback):
    """Write the merged report of an ``eval`` sweep into its sweep dir."""

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        # Hydra's callback API hands over the composed root; only the command and the sweep dir are read.
        if config.get("command") != "eval":
            return
        folder = Path(config.hydra.sweep.dir)
        try:
            path = build_report([folder], folder / "report")
        except ConfigError as error:  # e.g. every job failed before writing a record
            log.warning("sweep report: not written (%s)", error)
            return
        log.info("sweep report: %s", path)

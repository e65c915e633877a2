"""Learning curves from a run's CSV metrics (``logs/<name>/scalars/*.csv``, rows ``step,value``)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from mssearch.io import save_figure


def read_scalar(folder: Path, name: str) -> pd.DataFrame:
    """Columns step, value; empty when the metric was never logged."""
    path = Path(folder) / f"{name}.csv"
    if not path.exists() or path.stat().st_size == 0:
        return pd.DataFrame(columns=["step", "value"])
    return pd.read_csv(path, names=["step", "value"])


def plot_learning_curve(
    run: Path,
    experiment: str = "push",
    metric: str = "reward",
    window: int = 250,
    ylabel: str = "reward per push (Eq. 1, cm)",
) -> Path:
    """``learning_curve.png`` in ``run``: the training ``metric`` (rolling mean over ``window`` points) and the
    periodic evaluation of the policy beside its baselines (``eval_*`` metrics)."""
    scalars = Path(run) / "logs" / experiment / "scalars"
    figure, axis = plt.subplots(figsize=(7, 4))
    # One colour cycle and one legend over both axes: a twin axis restarts the cycle, and two legends overlap.
    colours = iter(plt.rcParams["axes.prop_cycle"].by_key()["color"] * 3)
    training = read_scalar(scalars, metric)
    if len(training):
        axis.plot(
            training["step"],
            training["value"].rolling(window, min_periods=1).mean(),
            label="training (rolling)",
            alpha=0.7,
            color=next(colours),
        )
    rates = axis.twinx() if any(scalars.glob("eval_*_rate.csv")) else None
    for path in sorted(scalars.glob("eval_*.csv")):
        curve = read_scalar(scalars, path.stem)
        if not len(curve):
            continue
        name = path.stem.removeprefix("eval_")
        style = "o-" if name.startswith("policy") else "--"
        target = rates if rates is not None and name.endswith("_rate") else axis
        label = "evaluation: " + name.replace("_", " ")
        target.plot(curve["step"], curve["value"], style, label=label, color=next(colours))
    if rates is not None:
        rates.set_ylabel("evaluation rates (success, target grasp)")
        rates.set_ylim(0, 1)
    axis.set_xlabel("environment steps")
    axis.set_ylabel(ylabel)
    axis.grid(alpha=0.3)
    handles, labels = axis.get_legend_handles_labels()
    if rates is not None:
        more = rates.get_legend_handles_labels()
        handles, labels = handles + more[0], labels + more[1]
    (rates if rates is not None else axis).legend(handles, labels, fontsize=7, loc="lower right")
    return save_figure(figure, Path(run) / "learning_curve.png")


def plot_fit(
    history: pd.DataFrame, path: Path, step: str, panels: list[tuple[str, str, list[tuple[str, str]]]]
) -> Path:
    """The curve of an offline fit (``rl/common/offline.py``'s history): one panel per ``(title, ylabel,
    [(column, label), ...])`` against ``step``, columns the history lacks left out, and a dashed line at the row
    whose weights were kept (``selected``)."""
    figure, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.8), squeeze=False)
    kept = history.loc[history["selected"], step] if "selected" in history else pd.Series(dtype=float)
    for axis, (title, ylabel, columns) in zip(axes[0], panels):
        for column, label in columns:
            if column in history:
                axis.plot(history[step], history[column], label=label)
        for at in kept:
            axis.axvline(at, color="grey", linestyle="--", linewidth=0.8)
        axis.set(xlabel=step, ylabel=ylabel, title=title)
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
    return save_figure(figure, path)

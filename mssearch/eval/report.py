"""Reports as a pure function of episode records (paper §VII: Fig. 3b/c, Table I, Table III).

- ``success_vs_actions``: for k = 1..25, the share of episodes that succeeded within k executed actions.
- ``summary``: success rate with a 95% Wilson interval, success within 17 actions, mean and std of the actions of
  successful retrievals (Table I; sample std, ddof=1), the shares of executed grasps and pushes (Table III), the
  executed grasps of the target and the share of them that lifted it, and median / 95th-percentile planning times
  (ms) per primitive.
- ``paired``: every two groups at the same heap size compared on the heaps (seeds) both ran: the episodes that
  only one of them retrieved within 17 actions, and McNemar's exact test on those.
Groups are (config, setup, heap): ``config`` is the label ``mssearch report`` gives records of differing
configurations (empty for one configuration, and then left out of the tables).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from mssearch.eval.records import EpisodeRecord
from mssearch.io import atomic_write_text, save_figure

MAX_K = 25
Z_95 = 1.959963984540054
GROUP = ["config", "setup", "heap"]


def wilson_interval(successes: int, total: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (0, 0 for no trials)."""
    if total == 0:
        return 0.0, 0.0
    share = successes / total
    centre = (share + z * z / (2 * total)) / (1 + z * z / total)
    half = z * math.sqrt(share * (1 - share) / total + z * z / (4 * total * total)) / (1 + z * z / total)
    return max(0.0, centre - half), min(1.0, centre + half)


def episodes_frame(records: list[EpisodeRecord]) -> pd.DataFrame:
    """One row per episode: config, setup, heap, seed, success, n_actions, stop."""
    columns = ["setup", "heap", "seed", "success", "n_actions", "stop"]
    return pd.DataFrame(
        [{"config": record.label, **{key: getattr(record, key) for key in columns}} for record in records],
        columns=["config", *columns],
    )


def actions_frame(records: list[EpisodeRecord]) -> pd.DataFrame:
    """One row per executed action, with its episode's setup and heap."""
    rows = [
        {
            "config": record.label,
            "setup": record.setup,
            "heap": record.heap,
            "seed": record.seed,
            **dataclasses.asdict(action),
        }
        for record in records
        for action in record.actions
    ]
    columns = [*GROUP, "seed", "type", "planning_ms", "grasp_planning_ms", "push_planning_ms", "asp_ms"]
    return pd.DataFrame(rows) if rows else pd.DataFrame(columns=columns)


def success_vs_actions(records: list[EpisodeRecord], max_k: int = MAX_K) -> pd.DataFrame:
    """Columns config, setup, heap, k, episodes, success_rate (share succeeded within k actions)."""
    episodes = episodes_frame(records)
    rows = []
    for (config, setup, heap), group in episodes.groupby(GROUP, sort=True):
        total = len(group)
        for k in range(1, max_k + 1):
            within = int((group["success"] & (group["n_actions"] <= k)).sum())
            rows.append(
                {
                    "config": config,
                    "setup": setup,
                    "heap": heap,
                    "k": k,
                    "episodes": total,
                    "success_rate": within / total,
                }
            )
    return pd.DataFrame(rows, columns=[*GROUP, "k", "episodes", "success_rate"])


def summary(records: list[EpisodeRecord]) -> pd.DataFrame:
    """One row per (config, setup, heap); see the module docstring."""
    episodes = episodes_frame(records)
    actions = actions_frame(records)
    rows = []
    for (config, setup, heap), group in episodes.groupby(GROUP, sort=True):
        total, successes = len(group), int(group["success"].sum())
        low, high = wilson_interval(successes, total)
        successful = group.loc[group["success"], "n_actions"]
        within = {k: int((group["success"] & (group["n_actions"] <= k)).sum()) for k in (17, 25)}
        mine = actions[(actions["config"] == config) & (actions["setup"] == setup) & (actions["heap"] == heap)]
        grasps, pushes = mine[mine["type"] == "grasp"], mine[mine["type"] == "push"]
        on_target = grasps[grasps["is_target"].astype(bool)] if "is_target" in grasps else grasps.iloc[:0]
        bands = {k: wilson_interval(within[k], total) for k in within}
        rows.append(
            {
                "config": config,
                "setup": setup,
                "heap": heap,
                "episodes": total,
                "success_rate": successes / total,
                "ci95_low": low,
                "ci95_high": high,
                "success_within_17": within[17] / total,
                "success_within_17_low": bands[17][0],
                "success_within_17_high": bands[17][1],
                "success_within_25": within[25] / total,
                "success_within_25_low": bands[25][0],
                "success_within_25_high": bands[25][1],
                "mean_actions_success": float(successful.mean()) if len(successful) else float("nan"),
                "std_actions_success": float(successful.std(ddof=1)) if len(successful) > 1 else float("nan"),
                "grasp_share": len(grasps) / len(mine) if len(mine) else float("nan"),
                "push_share": len(pushes) / len(mine) if len(mine) else float("nan"),
                "target_grasps": len(on_target),
                "target_lifts_per_grasp": float(on_target["lifted"].astype(bool).mean())
                if len(on_target)
                else float("nan"),
                "grasp_planning_ms_median": _quantile(mine, "grasp_planning_ms", 0.5),
                "grasp_planning_ms_p95": _quantile(mine, "grasp_planning_ms", 0.95),
                "push_planning_ms_median": _quantile(mine, "push_planning_ms", 0.5),
                "push_planning_ms_p95": _quantile(mine, "push_planning_ms", 0.95),
                "asp_ms_median": _quantile(mine, "asp_ms", 0.5),
                "asp_ms_p95": _quantile(mine, "asp_ms", 0.95),
                "stops": ", ".join(f"{k}: {v}" for k, v in group["stop"].value_counts().sort_index().items()),
            }
        )
    return pd.DataFrame(rows)


def mcnemar_p(up: int, down: int) -> float:
    """McNemar's exact test: the two-sided binomial p-value of ``up`` against ``down`` discordant pairs under 1/2
    (1.0 when there are none). Written out because it is three lines and scipy is not a dependency."""
    discordant = up + down
    tail = sum(math.comb(discordant, i) for i in range(min(up, down) + 1)) / 2**discordant
    return min(1.0, 2 * tail)


def detectable_difference(heaps: int, discordant: float, z_alpha: float = 1.959964, z_power: float = 0.841621) -> float:
    """The smallest paired difference in success (a share) that McNemar's test finds at two-sided 5% with 80%
    power on ``heaps`` paired heaps whose share ``discordant`` disagree: Connor's (1987) sample size
    n = (z_a sqrt(psi) + z_b sqrt(psi - d^2))^2 / d^2 solved for d by fixed-point iteration. About 8 points at 300
    heaps and 5 at 700 for psi = 0.22. NaN without heaps or discordant pairs."""
    if heaps <= 0 or discordant <= 0:
        return float("nan")
    difference = (z_alpha + z_power) * math.sqrt(discordant / heaps)
    for _ in range(50):
        spread = math.sqrt(max(discordant - difference**2, 0.0))
        difference = (z_alpha * math.sqrt(discordant) + z_power * spread) / math.sqrt(heaps)
    return min(difference, discordant)


def paired(records: list[EpisodeRecord], within: int = 17) -> pd.DataFrame:
    """Every two (config, setup) groups at the same heap size, on the seeds both ran: successes within ``within``
    actions of each, ``up`` (episodes the second retrieved and the first did not), ``down`` (the reverse),
    McNemar's exact p of up against down, and the difference in points these heaps could detect
    (:func:`detectable_difference` at the observed share of discordant heaps)."""
    episodes = episodes_frame(records)
    episodes["won"] = episodes["success"] & (episodes["n_actions"] <= within)
    rows = []
    for heap, at_heap in episodes.groupby("heap", sort=True):
        groups = {key: group.set_index("seed")["won"] for key, group in at_heap.groupby(["config", "setup"])}
        keys = sorted(groups)
        for index, first in enumerate(keys):
            for second in keys[index + 1 :]:
                seeds = groups[first].index.intersection(groups[second].index)
                if len(seeds) == 0:
                    continue
                a, b = groups[first].loc[seeds], groups[second].loc[seeds]
                up, down = int((b & ~a).sum()), int((a & ~b).sum())
                rows.append(
                    {
                        "heap": heap,
                        "first": _group_name(first),
                        "second": _group_name(second),
                        "heaps": len(seeds),
                        f"first_within_{within}": int(a.sum()),
                        f"second_within_{within}": int(b.sum()),
                        "up": up,
                        "down": down,
                        "mcnemar_p": mcnemar_p(up, down),
                        "detectable_points": 100 * detectable_difference(len(seeds), (up + down) / len(seeds)),
                    }
                )
    return pd.DataFrame(rows)


def _group_name(key: tuple[str, int]) -> str:
    config, setup = key
    return f"{config + ' ' if config else ''}setup {setup}"


def _quantile(frame: pd.DataFrame, column: str, q: float) -> float:
    if not len(frame) or column not in frame:
        return float("nan")
    return float(frame[column].quantile(q))


def drop_empty_config(frame: pd.DataFrame) -> pd.DataFrame:
    """Without the ``config`` column when every record has the one (unlabelled) configuration."""
    if "config" in frame and (frame["config"] == "").all():
        return frame.drop(columns="config")
    return frame


def plot_success_vs_actions(curves: pd.DataFrame, path: Path, title: str | None = None) -> None:
    """Success rate vs executed actions, one line per (config, setup, heap), with 95% Wilson bands."""
    figure, axis = plt.subplots(figsize=(6, 4))
    for (config, setup, heap), group in curves.groupby(GROUP, sort=True):
        total = int(group["episodes"].iloc[0])
        bands = [wilson_interval(int(round(rate * total)), total) for rate in group["success_rate"]]
        label = f"{config}: " if config else ""
        axis.plot(group["k"], group["success_rate"], label=f"{label}setup {setup}, heap {heap} (n={total})")
        axis.fill_between(group["k"], [b[0] for b in bands], [b[1] for b in bands], alpha=0.15)
    axis.set_xlabel("executed actions")
    axis.set_ylabel("success rate")
    axis.set_ylim(0, 1)
    axis.set_xlim(1, MAX_K)
    axis.grid(alpha=0.3)
    if title:
        axis.set_title(title)
    axis.legend(fontsize=8)
    save_figure(figure, path)


def success_table(curves: pd.DataFrame) -> pd.DataFrame:
    """Success rate by k (rows) and group (columns, e.g. ``setup 1 heap 10``)."""
    wide = curves.pivot_table(index="k", columns=GROUP, values="success_rate")
    wide.columns = [f"{c + ': ' if c else ''}setup {setup} heap {heap}" for c, setup, heap in wide.columns]
    return wide


def write_reports(records: list[EpisodeRecord], folder: Path) -> dict[str, Path]:
    """Write success_vs_actions.{csv,md,png} and summary.{csv,md} into ``folder``; return their paths."""
    folder = Path(folder)
    curves = success_vs_actions(records)
    table = summary(records)
    wide = success_table(curves)
    paths = {
        name: folder / name
        for name in (
            "success_vs_actions.csv",
            "success_vs_actions.md",
            "success_vs_actions.png",
            "summary.csv",
            "summary.md",
        )
    }
    atomic_write_text(paths["success_vs_actions.csv"], drop_empty_config(curves).to_csv(index=False))
    atomic_write_text(paths["success_vs_actions.md"], wide.to_markdown(floatfmt=".2f") + "\n")
    table = drop_empty_config(table)
    atomic_write_text(paths["summary.csv"], table.to_csv(index=False))
    atomic_write_text(paths["summary.md"], table.to_markdown(index=False, floatfmt=".3g") + "\n")
    plot_success_vs_actions(curves, paths["success_vs_actions.png"])
    return paths

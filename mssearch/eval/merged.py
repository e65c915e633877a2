"""``mssearch report PATH...``: every ``episodes.jsonl`` below the paths merged into one report (paper §VII).

Writes into one folder:

- ``success_vs_actions.{csv,md}`` for every setup x heap (Fig. 3b/c) and ``success_vs_actions_heap{N}.png``, one
  per heap with the setups' curves and their 95% Wilson bands;
- ``table1.{csv,md}`` (Table I): mean +- std of executed actions over successful retrievals, success within 17
  and within 25 actions with 95% intervals, the paper's numbers beside ours;
- ``table3.{csv,md}`` (Table III): shares of executed grasps and pushes per setup;
- ``planning_times.{csv,md}``: push planning (FSP vs learned; the paper: "seconds" vs "< 10 ms"), the grasp
  planner and the action selection, median and 95th percentile in ms;
- ``destinations.{csv,md}``: lifted occluders that ended beside the secondary bin, lifted targets that ended
  outside the drop region;
- ``targets.{csv,md}``: success within 17 actions by the target's kind, per setup (heaps pooled), hardest first,
  and which kinds no episode retrieved: what the object set lets any policy reach;
- ``paired.{csv,md}``: every two setups (and configurations) at the same heap size on the heaps both ran: the
  episodes only one retrieved within 17 actions, McNemar's exact test, and the difference those heaps detect;
- ``oracle.{csv,md}`` and ``oracle_refusals.{csv,md}``, where the records have physics-oracle rows (``eval.oracle``,
  ``mssearch/eval/oracle.py``): per setup, heap, grasp policy and target kind, the decisions graspable in physics,
  offered, offered but refused by the primitive before it moved, precision and recall, and which analytic check
  refuses the grasps that lift; ``oracle_reliability`` (the lift rate of each policy's plans by quality) and
  ``oracle_thresholds`` (precision and recall had each policy offered from quality t);
- ``runs.csv`` (one row per records folder: what produced it) and ``report.md`` putting it all together.

Records of differing configurations are kept apart: each folder's ``provenance.json`` holds its comparable
configuration (:mod:`mssearch.eval.provenance`); when folders differ in a setting other than setup and heap,
each distinct configuration gets a label (A, B, ...), every table keeps the labels apart, and the report lists
the settings that differ. A seed recorded twice for the same configuration, setup and heap counts once.
"""

from __future__ import annotations

import dataclasses
import json
import string
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from mssearch.config import ConfigError
from mssearch.eval.oracle import oracle_table, read_oracle, refusal_table, reliability_table, threshold_table
from mssearch.eval.provenance import differing_keys, read_provenance
from mssearch.eval.records import RECORDS, EpisodeRecord, read_records
from mssearch.eval.report import (
    actions_frame,
    drop_empty_config,
    paired,
    plot_success_vs_actions,
    success_table,
    success_vs_actions,
    summary,
)
from mssearch.io import atomic_write_text
from mssearch.seeds import split_name

# The paper's numbers (§VII). Table I: mean and std of actions for successful retrievals; success within 17
# actions as stated in the text (the other setups are only drawn in Fig. 3, not given as numbers).
PAPER_TABLE1 = {
    (1, 10): (6.86, 4.22),
    (2, 10): (6.59, 6.24),
    (3, 10): (6.42, 4.22),
    (4, 10): (6.03, 5.27),
    (1, 20): (10.06, 3.84),
    (2, 20): (8.22, 5.46),
    (3, 20): (4.92, 3.71),
    (4, 20): (6.73, 4.72),
}
PAPER_SUCCESS_17 = {(1, 10): "~60%", (3, 10): "~80%", (4, 10): "~80%", (1, 20): "< 32%", (4, 20): "79%"}
# Table III: executed grasps / pushes of the original (heuristic) ASP and of the learned ASP; humans (MS paper).
PAPER_TABLE3 = {"heuristic": ("86.3%", "13.7%"), "learned": ("67.9%", "32.1%")}
# Setups whose selection is learned (3 and 4: the paper's DQN ASP; 5: the selection over all objects), and those
# with the learned push policy (conf/setup/N.yaml).
LEARNED_SELECTION, LEARNED_PUSH = (3, 4, 5), (2, 4, 5)
PAPER_HUMANS = "humans (physical, MS paper): parallel-jaw 15.9%, suction 58.2%, push 25.9%"


@dataclass
class RunRecords:
    """The records of one folder (of one configuration) and what produced them."""

    folder: Path
    records: list[EpisodeRecord]
    provenance: dict | None


def collect(paths: list[str | Path]) -> list[RunRecords]:
    """Every records folder below ``paths`` (a one-line ConfigError for a missing path or no records)."""
    if not paths:
        raise ConfigError("mssearch report needs at least one PATH: a run or sweep folder holding episodes.jsonl")
    files: list[Path] = []
    for path in map(Path, paths):
        if not path.exists():
            raise ConfigError(f"report path {path} does not exist; give a run or sweep folder of 'mssearch eval'")
        found = [path] if path.is_file() else sorted(path.rglob(RECORDS))
        found = [file for file in found if file.name == RECORDS]
        if not found:
            raise ConfigError(f"report path {path} holds no {RECORDS}; give a run or sweep folder of 'mssearch eval'")
        files.extend(file for file in found if file not in files)
    runs = []
    for file in files:
        records = read_records(file)
        if records:
            runs.append(RunRecords(file.parent, records, read_provenance(file.parent)))
    if not runs:
        raise ConfigError(f"the {RECORDS} files below {', '.join(map(str, paths))} hold no finished episode")
    return runs


def label_configurations(runs: list[RunRecords]) -> tuple[list[str], dict[str, str]]:
    """Each run's configuration label ('' when all runs share one) and label -> description."""
    configs = [run.provenance["config"] for run in runs if run.provenance is not None]
    keys = differing_keys(configs)
    unrecorded = any(run.provenance is None for run in runs)
    if not keys and not (unrecorded and configs):
        return [""] * len(runs), {}
    signatures: list[str] = []
    for run in runs:
        if run.provenance is None:
            signatures.append("configuration not recorded (no provenance.json)")
        else:
            config = run.provenance["config"]
            signatures.append(", ".join(f"{key}={_short(config[key])}" for key in keys if key in config) or "-")
    names: dict[str, str] = {}
    for signature in signatures:
        if signature not in names:
            names[signature] = _label(len(names))
    return [names[signature] for signature in signatures], {label: sig for sig, label in names.items()}


def merge(
    runs: list[RunRecords], labelled: tuple[list[str], dict[str, str]] | None = None
) -> tuple[list[EpisodeRecord], dict[str, str], int]:
    """The labelled records (one per config, setup, heap and seed), the labels, and how many duplicates went;
    ``labelled`` is :func:`label_configurations` of ``runs`` when the caller has it already."""
    labels, descriptions = labelled if labelled is not None else label_configurations(runs)
    seen: set[tuple] = set()
    merged, duplicates = [], 0
    for run, label in zip(runs, labels):
        for record in run.records:
            key = (label, record.setup, record.heap, record.seed)
            if key in seen:
                duplicates += 1
                continue
            seen.add(key)
            merged.append(dataclasses.replace(record, label=label))
    return merged, descriptions, duplicates


def table1(table: pd.DataFrame) -> pd.DataFrame:
    """Table I beside the paper: one row per (config, setup, heap)."""
    rows = []
    for row in table.itertuples():
        paper = PAPER_TABLE1.get((int(row.setup), int(row.heap)))
        rows.append(
            {
                "config": row.config,
                "setup": row.setup,
                "heap": row.heap,
                "episodes": row.episodes,
                "actions (successes), mean ± std": _mean_std(row.mean_actions_success, row.std_actions_success),
                "paper mean ± std": f"{paper[0]:.2f} ± {paper[1]:.2f}" if paper else "-",
                "success ≤ 17 [95% CI]": _rate(
                    row.success_within_17, row.success_within_17_low, row.success_within_17_high
                ),
                "paper success ≤ 17": PAPER_SUCCESS_17.get((int(row.setup), int(row.heap)), "-"),
                "success ≤ 25 [95% CI]": _rate(
                    row.success_within_25, row.success_within_25_low, row.success_within_25_high
                ),
            }
        )
    return drop_empty_config(pd.DataFrame(rows))


def table3(records: list[EpisodeRecord]) -> pd.DataFrame:
    """Table III: executed grasps and pushes per (config, setup), both heaps pooled, and per heap."""
    actions = actions_frame(records)
    asp_of = {record.setup: "learned" if record.setup in LEARNED_SELECTION else "heuristic" for record in records}
    rows = []
    for (config, setup), group in actions.groupby(["config", "setup"], sort=True):
        heaps = sorted(group["heap"].unique())
        for heap in [*heaps, "both"] if len(heaps) > 1 else heaps:
            mine = group if heap == "both" else group[group["heap"] == heap]
            total = len(mine)
            paper = PAPER_TABLE3[asp_of[setup]]
            rows.append(
                {
                    "config": config,
                    "setup": setup,
                    "ASP": asp_of[setup],
                    "heap": heap,
                    "executed actions": total,
                    "grasps": f"{(mine['type'] == 'grasp').mean():.1%}" if total else "-",
                    "pushes": f"{(mine['type'] == 'push').mean():.1%}" if total else "-",
                    "paper grasps / pushes": f"{paper[0]} / {paper[1]}",
                }
            )
    return drop_empty_config(pd.DataFrame(rows))


def destinations(records: list[EpisodeRecord]) -> pd.DataFrame:
    """Where lifted objects ended, per (config, setup, heap): occluders lifted and those that did not end in the
    secondary bin (beside it), targets lifted and those not at rest in the drop region."""
    actions = actions_frame(records)
    if not {"lifted", "delivered", "is_target"} <= set(actions.columns):
        return pd.DataFrame()
    rows = []
    for (config, setup, heap), group in actions.groupby(["config", "setup", "heap"], sort=True):
        lifted = group[(group["type"] == "grasp") & group["lifted"].astype(bool)]
        occluders, targets = lifted[~lifted["is_target"].astype(bool)], lifted[lifted["is_target"].astype(bool)]
        rows.append(
            {
                "config": config,
                "setup": setup,
                "heap": heap,
                "occluders lifted": len(occluders),
                "beside the secondary bin": int((~occluders["delivered"].astype(bool)).sum()),
                "targets lifted": len(targets),
                "outside the drop region": int((~targets["delivered"].astype(bool)).sum()),
            }
        )
    return drop_empty_config(pd.DataFrame(rows))


def planning_times(records: list[EpisodeRecord]) -> pd.DataFrame:
    """Median and 95th percentile (ms) of push planning, grasp planning and action selection per setup, over the
    executed actions (records keep per-action timings)."""
    actions = actions_frame(records)
    for column in ("push_planning_ms", "grasp_planning_ms", "asp_ms"):
        if column not in actions:
            actions[column] = float("nan")
    rows = []
    for (config, setup), group in actions.groupby(["config", "setup"], sort=True):
        rows.append(
            {
                "config": config,
                "setup": setup,
                "push policy": "learned (SAC)" if int(setup) in LEARNED_PUSH else "FSP",
                "push planning ms, median": group["push_planning_ms"].median(),
                "push planning ms, p95": group["push_planning_ms"].quantile(0.95),
                "grasp planning ms, median": group["grasp_planning_ms"].median(),
                "grasp planning ms, p95": group["grasp_planning_ms"].quantile(0.95),
                "ASP ms, median": group["asp_ms"].median(),
                "ASP ms, p95": group["asp_ms"].quantile(0.95),
                "executed actions": len(group),
            }
        )
    return drop_empty_config(pd.DataFrame(rows))


def targets_table(records: list[EpisodeRecord]) -> pd.DataFrame:
    """Success within 17 actions by target kind: one row per (config, target) with its episodes, the share over
    all setups and heaps, and per setup "successes/episodes" (heaps pooled); hardest kinds first. Empty for no
    records."""
    rows = [
        {
            "config": record.label,
            "target": record.target,
            "setup": record.setup,
            "success": record.success and record.n_actions <= 17,
        }
        for record in records
    ]
    if not rows:
        return pd.DataFrame(columns=["config", "target", "episodes", "success ≤ 17"])
    frame = pd.DataFrame(rows)
    table = []
    for (config, target), group in frame.groupby(["config", "target"], sort=True):
        row = {"config": config, "target": target, "episodes": len(group), "success ≤ 17": group["success"].mean()}
        for setup, mine in group.groupby("setup", sort=True):
            row[f"setup {setup}"] = f"{int(mine['success'].sum())}/{len(mine)}"
        table.append(row)
    result = pd.DataFrame(table).sort_values(["config", "success ≤ 17", "target"], kind="stable")
    setups = sorted(c for c in result.columns if c.startswith("setup "))
    result = result[["config", "target", "episodes", "success ≤ 17", *setups]].fillna("-")
    return drop_empty_config(result.reset_index(drop=True))


def never_retrieved(targets: pd.DataFrame) -> tuple[list[str], int, int]:
    """The target kinds with no success within 17 actions in ``targets_table``, the episodes that drew one, and all
    episodes."""
    if targets.empty:
        return [], 0, 0
    never = targets[targets["success ≤ 17"] == 0]
    return sorted(set(never["target"])), int(never["episodes"].sum()), int(targets["episodes"].sum())


def runs_frame(runs: list[RunRecords], labels: list[str]) -> pd.DataFrame:
    """What produced each records folder."""
    rows = []
    for run, label in zip(runs, labels):
        stamp = run.provenance or {}
        pairs = sorted({(record.setup, record.heap) for record in run.records})
        checkpoints = stamp.get("checkpoints", {})
        objects = stamp.get("object_set", {})
        rows.append(
            {
                "config": label,
                "folder": str(run.folder),
                "setup/heap": ", ".join(f"{s}/{h}" for s, h in pairs),
                "episodes": len(run.records),
                "config_id": stamp.get("config_id", "-"),
                "git commit": ", ".join(_run_commits(run)),
                "checkpoints": ", ".join(
                    f"{key.split('.')[0]} {Path(value['path']).name} {value['sha256'][:12]}"
                    for key, value in checkpoints.items()
                )
                or "-",
                "objects": f"{objects.get('source', '-')} ({objects.get('count', '-')} kinds, "
                f"{objects.get('targets', objects.get('count', '-'))} targets, {objects.get('names_sha256', '-')})"
                if objects
                else "-",
            }
        )
    return drop_empty_config(pd.DataFrame(rows))


def build_report(paths: list[str | Path], folder: Path) -> Path:
    """Merge the records below ``paths`` and write the report into ``folder``; return report.md's path."""
    runs = collect(paths)
    labelled = label_configurations(runs)
    labels = labelled[0]
    records, descriptions, duplicates = merge(runs, labelled)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    curves = success_vs_actions(records)
    table = summary(records)
    wide = success_table(curves)
    frames = {
        "table1": table1(table),
        "table3": table3(records),
        "planning_times": planning_times(records),
        "destinations": destinations(records),
        "targets": targets_table(records),
        "paired": paired(records),
        "runs": runs_frame(runs, labels),
        "summary": drop_empty_config(table),
    }
    judged = read_oracle([Path(path) for path in paths])
    if len(judged):
        frames["oracle"] = oracle_table(judged)
        frames["oracle_refusals"] = refusal_table(judged)
        frames["oracle_reliability"] = reliability_table(judged)
        frames["oracle_thresholds"] = threshold_table(judged)
    atomic_write_text(folder / "success_vs_actions.csv", drop_empty_config(curves).to_csv(index=False))
    atomic_write_text(folder / "success_vs_actions.md", wide.to_markdown(floatfmt=".2f") + "\n")
    for name, frame in frames.items():
        atomic_write_text(folder / f"{name}.csv", frame.to_csv(index=False))
        if name != "runs":
            atomic_write_text(folder / f"{name}.md", frame.to_markdown(index=False, floatfmt=".3g") + "\n")
    plots = []
    for (config, heap), group in curves.groupby(["config", "heap"], sort=True):
        name = f"success_vs_actions_heap{heap}{'_' + config if config else ''}.png"
        title = f"heap of {heap}" + (f", configuration {config}" if config else "")
        plot_success_vs_actions(group, folder / name, title)
        plots.append(name)
    text = _markdown(records, frames, wide, plots, descriptions, duplicates, runs)
    atomic_write_text(folder / "report.md", text)
    return folder / "report.md"


def _markdown(
    records: list[EpisodeRecord],
    frames: dict[str, pd.DataFrame],
    wide: pd.DataFrame,
    plots: list[str],
    descriptions: dict[str, str],
    duplicates: int,
    runs: list[RunRecords],
) -> str:
    commits = sorted({commit for run in runs for commit in _run_commits(run)})
    splits = pd.Series([_split(record) for record in records]).value_counts()
    lines = [
        "# Mechanical Search benchmark report",
        "",
        f"{len(records)} episodes from {len(runs)} records folder(s); git commit(s): {', '.join(commits)}.",
        "Seed splits of these heaps: " + ", ".join(f"{split} {count}" for split, count in splits.items()) + ".",
        "Success within k = share of episodes whose target reached the drop region within k executed actions;",
        "95% intervals are Wilson score intervals. The paper's numbers: Zenkri et al., §VII (100 simulated",
        "rollouts per setup and heap).",
        "",
    ]
    if descriptions:
        lines += [
            "## Differing configurations (kept apart)",
            "",
            "These records were produced with different settings; every table keeps them apart by label.",
            "",
        ]
        lines += [f"- **{label}**: {description}" for label, description in sorted(descriptions.items())]
        lines.append("")
    dirty = [commit for commit in commits if "-dirty" in commit]
    if dirty:
        count = sum("-dirty" in commit for run in runs for commit in _record_commits(run))
        lines += [
            f"**Uncommitted changes: {count} of the {len(records)} records were written from a source tree with "
            f"uncommitted changes** ({', '.join(dirty)}): no commit reproduces them.",
            "",
        ]
    if duplicates:
        lines += [
            f"{duplicates} record(s) repeated a seed of the same configuration, setup and heap; counted once.",
            "",
        ]
    lines += ["## Table I: actions for successful retrievals, success within 17 and 25 actions", ""]
    lines += [frames["table1"].to_markdown(index=False), ""]
    lines += ["## Success vs executed actions (Fig. 3b/c)", ""]
    lines += [f"![{plot}]({plot})" for plot in plots]
    lines += ["", wide.loc[[k for k in (1, 3, 5, 10, 15, 17, 20, 25) if k in wide.index]].to_markdown(floatfmt=".2f")]
    lines += ["", "## Table III: proportions of executed actions", ""]
    lines += [frames["table3"].to_markdown(index=False), "", PAPER_HUMANS + ".", ""]
    lines += ["## Planning times (ms, per executed action)", ""]
    lines += [frames["planning_times"].to_markdown(index=False, floatfmt=".3g")]
    lines += ["", 'The paper: FSP "multiple seconds" per push, the learned push policy "< 10 ms".', ""]
    if len(frames["destinations"]):
        lines += ["## Where lifted objects ended", ""]
        lines += [frames["destinations"].to_markdown(index=False), ""]
    kinds, drew, total = never_retrieved(frames["targets"])
    if total:
        lines += ["## Success by target kind (within 17 actions; per setup, heaps pooled)", ""]
        if kinds:
            lines += [
                f"No episode retrieved {', '.join(kinds)}: {drew} of {total} episodes ({drew / total:.0%}) drew one "
                "of these targets.",
                "",
            ]
        lines += [frames["targets"].to_markdown(index=False, floatfmt=".2f"), ""]
    if len(frames["paired"]):
        lines += ["## Paired comparisons (the same heaps; success within 17 actions)", ""]
        lines += [
            "up: heaps the second retrieved and the first did not; down: the reverse; p: McNemar's exact test;",
            "detectable_points: the difference these heaps detect at 5% with 80% power, at their discordance.",
            "",
            frames["paired"].to_markdown(index=False, floatfmt=".3g"),
            "",
        ]
    if "oracle" in frames and len(frames["oracle"]):
        lines += ["## Grasp decisions against the physics oracle (target decisions)", ""]
        lines += [
            "graspable: a sampled grasp (top-down or tilted) or a judged policy's own grasp lifted the target from",
            "the decision's state; offered: the policy planned a grasp at or above its own threshold; precision:",
            "offered grasps that lift / offered; recall: offered and lifting / graspable.",
            "",
            frames["oracle"].to_markdown(index=False, floatfmt=".2f"),
            "",
        ]
        if len(frames["oracle_refusals"]):
            lines += ["Which analytic check refuses the sampled grasps that lifted the target:", ""]
            lines += [frames["oracle_refusals"].to_markdown(index=False, floatfmt=".2f"), ""]
        if len(frames["oracle_reliability"]):
            lines += [
                "Reliability: each policy's executed plans of the target by quality, and the share that lifted:",
                "",
            ]
            lines += [frames["oracle_reliability"].to_markdown(index=False, floatfmt=".2f"), ""]
        if len(frames["oracle_thresholds"]):
            lines += ["Each policy's precision and recall had it offered its plan from quality t:", ""]
            lines += [frames["oracle_thresholds"].to_markdown(index=False, floatfmt=".2f"), ""]
    lines += ["## Stops", ""]
    lines += [
        frames["summary"][[c for c in ("config", "setup", "heap", "stops") if c in frames["summary"]]].to_markdown(
            index=False
        ),
        "",
    ]
    lines += ["## What produced these records", "", frames["runs"].to_markdown(index=False), ""]
    configs = {json.dumps((run.provenance or {}).get("config", {}), sort_keys=True) for run in runs}
    if len(configs) == 1 and runs[0].provenance is not None:
        shared = {k: v for k, v in runs[0].provenance["config"].items() if not k.startswith(("setup.", "heap"))}
        lines += [
            "<details><summary>configuration</summary>",
            "",
            "```json",
            json.dumps(shared, indent=1),
            "```",
            "",
            "</details>",
            "",
        ]
    return "\n".join(lines)


def _split(record: EpisodeRecord) -> str:
    """The seed split of a record's heap (records written before splits existed: from its seed)."""
    return str(split_name(record.seed, record.split) or "none")


def _record_commits(run: RunRecords) -> list[str]:
    """The commit that wrote each of a folder's records: the record's own stamp, else (older records) the folder's
    provenance, which a resumed run rewrites with its own commit."""
    fallback = str((run.provenance or {}).get("git_commit", "unknown"))
    return [_commit(str(record.git_commit or fallback)) for record in run.records]


def _run_commits(run: RunRecords) -> list[str]:
    """The commits that wrote a folder's records, each once."""
    return sorted(set(_record_commits(run)))


def _commit(commit: str) -> str:
    """A commit stamp shortened to 12 digits; a dirty tree's stamp keeps its diff's hash (or, older records, the
    bare ``-dirty``)."""
    base, dirty, diff = commit.partition("-dirty")
    return base[:12] + (f"-dirty{diff}" if dirty else "")


def _label(index: int) -> str:
    letters = string.ascii_uppercase
    return letters[index] if index < len(letters) else f"C{index}"


def _short(value: Any) -> str:
    text = str(value)
    return text if len(text) <= 40 else text[:12] + "…"


def _mean_std(mean: float, std: float) -> str:
    if pd.isna(mean):
        return "-"
    return f"{mean:.2f} ± {std:.2f}" if not pd.isna(std) else f"{mean:.2f}"


def _rate(share: float, low: float, high: float) -> str:
    return f"{share:.0%} [{low:.0%}, {high:.0%}]"

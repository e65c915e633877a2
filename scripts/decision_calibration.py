"""The grasp network's P(lift) at the decision, not per candidate: fitted on held-out train states, checked on
validation records.

    python scripts/decision_calibration.py OUT_DIR [--labels docs/grasp_training/labels] [--validation CELL ...]
        [--unpacked DIR]

A candidate's P(lift) is calibrated on held-out candidates (``mssearch train grasp``: Platt scaling), but the plug-in
offers the best-scored of about 50 candidates, and the best of many noisy scores is over-predicted (the winner's
curse). This script measures that and fits the map a selection and a threshold need, P(lift) of the grasp that is
offered:

1. *Fit*, on train-split states the shipped network never learned from (the packed label shards of ``--labels``,
   unpacked: their crops rendered again): per state and object, the executed candidate the shipped network ranks
   first among all the labelled ones (the plug-in's choice among those; a refused one is what the plug-in's reach
   check skips) and whether it lifted; Platt scaling (``fit_calibration``) of its calibrated logit.
2. *Check*, on validation records (``--validation``: eval cells with the shipped network): every executed grasp's
   stored quality, mapped through the fitted (T, b) (a monotone map: the same grasps are chosen), against whether
   it lifted, per bin and per target / other object, before and after.

Writes ``OUT_DIR/decisions.json`` (T, b, the fit's size), ``fit.csv`` (the fitted decisions) and
``reliability.md``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from mssearch.cli import experiment_for
from mssearch.policies.learned.checkpoints import GRASP_FILE, resolve
from mssearch.policies.learned.grasp import LearnedGraspPolicy
from mssearch.rl.grasp.labels import listed_parts, packed_files, unpack_shard
from mssearch.rl.grasp.supervised import fit_calibration

BINS = [0.0, 0.3, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 1.0]


def fitted_decisions(policy: LearnedGraspPolicy, folders: list[Path]) -> pd.DataFrame:
    """Per (state, object) of the unpacked shards: the shipped network's first-ranked executed candidate, its
    calibrated logit and label."""
    rows = []
    for folder in folders:
        for entry in listed_parts(folder):
            with np.load(folder / entry["part"]) as part:
                executed = part["executed"]
                if not executed.any():
                    continue
                columns = [part["opening"][:, None], part["depth"][:, None]]
                if policy.approach:
                    columns.append(part["tilt"])
                grasps = np.concatenate(columns, axis=1).astype(np.float32)
                logits = policy.scores(part["crop"].astype(np.float32), grasps)
                for body in np.unique(part["body"][executed]):
                    on = np.flatnonzero(executed & (part["body"] == body))
                    best = on[int(np.argmax(logits[on]))]
                    rows.append(
                        {
                            "shard": folder.name,
                            "part": entry["part"],
                            "seed": int(entry["seed"]),
                            "target": bool(part["is_target"][best]),
                            "source": str(part["source"][best]),
                            "logit": float(policy.calibrated(float(logits[best]))),
                            "lifted": bool(part["lifted"][best]),
                        }
                    )
    return pd.DataFrame(rows)


def validation_grasps(cells: list[Path]) -> pd.DataFrame:
    rows = []
    for cell in cells:
        with open(cell / "episodes.jsonl", encoding="utf-8") as records:
            for line in records:
                for action in json.loads(line)["actions"]:
                    if action["type"] == "grasp":
                        rows.append(
                            {
                                "cell": cell.name,
                                "target": action["is_target"],
                                "quality": action["quality"],
                                "lifted": action["lifted"],
                            }
                        )
    return pd.DataFrame(rows)


def reliability(frame: pd.DataFrame, column: str) -> pd.DataFrame:
    binned = pd.cut(frame[column], BINS, include_lowest=True)
    return (
        frame.assign(bin=binned.astype(str))
        .groupby(["target", "bin"], sort=True)
        .agg(grasps=(column, "size"), predicted=(column, "mean"), lifted=("lifted", "mean"))
        .reset_index()
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--labels", type=Path, default=Path("docs/grasp_training/labels"))
    parser.add_argument("--validation", type=Path, nargs="*", default=[])
    parser.add_argument("--unpacked", type=Path, default=None, help="where the shards' crops are rendered again")
    args = parser.parse_args()
    torch.set_num_threads(1)
    spec = experiment_for(["command=train_grasp"])
    policy = LearnedGraspPolicy(resolve(None, GRASP_FILE), spec.setup.section("grasp"), 1)
    args.out.mkdir(parents=True, exist_ok=True)
    # The crops are rendered again into a scratch folder (``--unpacked`` keeps them for a rerun).
    scratch = args.unpacked or Path(tempfile.mkdtemp(prefix="unpacked_"))
    packs = packed_files([args.labels])
    folders = [unpack_shard(spec, path, scratch / path.name.split(".")[0]) for path in packs]
    fit = fitted_decisions(policy, folders)
    temperature, bias = fit_calibration(fit["logit"].to_numpy(), fit["lifted"].to_numpy())
    fit["before"] = 1.0 / (1.0 + np.exp(-fit["logit"]))
    fit["after"] = 1.0 / (1.0 + np.exp(-(fit["logit"] / temperature + bias)))
    fit.to_csv(args.out / "fit.csv", index=False)
    summary = {
        "temperature": temperature,
        "bias": bias,
        "decisions": len(fit),
        "lifted": int(fit["lifted"].sum()),
        "states": int(fit.groupby(["shard", "part"]).ngroups),
        "shards": sorted(fit["shard"].unique().tolist()),
    }
    (args.out / "decisions.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    lines = [f"# The offered grasp's P(lift): Platt T = {temperature:.3f}, b = {bias:.3f}", ""]
    lines += [
        f"Fitted on {len(fit)} first-ranked executed candidates of {summary['states']} held-out train states "
        f"({summary['lifted']} lifted; shards {', '.join(summary['shards'])}).",
        "",
    ]
    for name, column in (("fit, before", "before"), ("fit, after", "after")):
        lines += [f"## {name}", "", reliability(fit.rename(columns={column: "p"}), "p").to_markdown(index=False), ""]
    if args.validation:
        grasps = validation_grasps(args.validation)
        z = np.log(grasps["quality"].clip(1e-6, 1 - 1e-6) / (1 - grasps["quality"].clip(1e-6, 1 - 1e-6)))
        grasps["after"] = 1.0 / (1.0 + np.exp(-(z / temperature + bias)))
        grasps.to_csv(args.out / "validation.csv", index=False)
        cells = ", ".join(cell.name for cell in args.validation)
        for name, column in (("validation, as shipped", "quality"), ("validation, mapped", "after")):
            lines += [f"## {name} ({cells})", "", reliability(grasps, column).to_markdown(index=False), ""]
        overall = grasps.groupby("target").agg(
            grasps=("lifted", "size"), shipped=("quality", "mean"), mapped=("after", "mean"), lifted=("lifted", "mean")
        )
        lines += ["## validation, mean per grasp", "", overall.reset_index().to_markdown(index=False), ""]
    (args.out / "reliability.md").write_text("\n".join(lines), encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

"""Copy trained policies into the package (``mssearch/checkpoints/``) with a manifest of hashes and model cards.

    python scripts/ship_checkpoints.py --push outputs/runs/push3 --asp outputs/runs/asp1 \
        [--push-history outputs/runs/push2] [--note-push TEXT] [--note-asp TEXT]

Each run dir must hold the exported inference weights (``push_policy.pt`` / ``asp_policy.pt``) that
``mssearch train`` writes; the card records the command (the run's Hydra overrides), the budget used (steps,
updates, episodes from the export's metadata, beside the paper's), the last periodic evaluation, the learning
curve (copied beside the card) and the file's SHA-256. A maintainer's tool, not part of the installed package.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import torch

from mssearch.policies.learned.checkpoints import (
    ASP_FILE,
    GRASP_FILE,
    MANIFEST,
    PUSH_FILE,
    SELECTION_FILE,
    SHIPPED,
    sha256,
)
from mssearch.rl.common.curves import read_scalar

TITLES = {"push": "SAC push policy, paper §IV", "asp": "DQN action selection policy, paper §V"}
PAPER_BUDGET = {
    "push": "12,000 episodes of 5 pushes (60,000 steps), 5 updates per step (300,000 updates)",
    "asp": "300 episodes of at most 25 steps, 20 updates per step",
}


def _overrides(run: Path) -> list[str]:
    path = run / ".hydra" / "overrides.yaml"
    if not path.is_file():
        return []
    items = [line[2:].strip() for line in path.read_text().splitlines() if line.startswith("- ")]
    return [item for item in items if not item.startswith(("command=", "train="))]


def _environment(kind: str, config: dict) -> str:
    if kind == "push":
        env = config.get("push_env", {})
        return f"- **Environment**: `mssearch/Push-v0`, heaps of {env.get('heap')}, {env.get('pushes')} pushes each"
    setup = config.get("setup", {})
    push = str(setup.get("push")).split(".")[-1]
    return (
        "- **Environment**: `mssearch/ActionSelection-v0`, heaps of "
        f"{config.get('asp_env', {}).get('heap', config.get('heap'))}; q_grasp from the grasp planner, "
        f"q_push from the {push} push policy (setup {setup.get('id')}'s components)"
    )


def _last_evaluation(run: Path, experiment: str) -> dict[str, tuple[int, float]]:
    scalars = run / "logs" / experiment / "scalars"
    found = {}
    for path in sorted(scalars.glob("eval_*.csv")):
        frame = read_scalar(scalars, path.stem)
        if len(frame):
            found[path.stem.removeprefix("eval_")] = (int(frame["step"].iloc[-1]), float(frame["value"].iloc[-1]))
    return found


def ship(kind: str, run: Path, history: list[Path], note: str) -> dict:
    name = PUSH_FILE if kind == "push" else ASP_FILE
    source = run / name
    meta = torch.load(source, map_location="cpu", weights_only=False).get("meta", {})
    target = SHIPPED / name
    shutil.copyfile(source, target)
    curve = f"{kind}_learning_curve.png"
    if (run / "learning_curve.png").is_file():
        shutil.copyfile(run / "learning_curve.png", SHIPPED / curve)
    digest = sha256(target)
    experiment = "push" if kind == "push" else "asp"
    evaluation = _last_evaluation(run, experiment)
    command = " ".join(["mssearch train", kind, *_overrides(run)])
    earlier = [" ".join(["mssearch train", kind, *_overrides(path)]) for path in history]
    config = meta.get("config", {})
    # The algorithm's section (sac / dqn); runs from before the split named it train.
    train = config.get("sac" if kind == "push" else "dqn") or config.get("train", {})
    lines = [
        f"# Model card: `{name}` ({TITLES[kind]})",
        "",
        f"- **SHA-256**: `{digest}` ({target.stat().st_size:,} bytes; inference weights only)",
        f"- **Trained by**: `{command}`"
        + (f", resumed from: {'; '.join(f'`{e}`' for e in earlier)}" if earlier else ""),
        f"- **Budget used**: {meta.get('frames', '?'):,} environment steps, {meta.get('updates', '?'):,} updates"
        + (f", {meta['episodes']:,} episodes" if "episodes" in meta else "")
        + f" (the paper: {PAPER_BUDGET[kind]})",
        f"- **Hyperparameters**: batch {train.get('batch_size')}, lr {train.get('lr')}, gamma {train.get('gamma')}, "
        f"tau {train.get('tau')}, {train.get('updates_per_step')} updates per step, buffer {train.get('buffer_size')}",
        _environment(kind, config),
        "- **Last periodic evaluation** (the first heaps of the validation split, seeds from 2,000,000; runs trained "
        "before the seed splits existed evaluated on the legacy block from 1,000,000; both disjoint from training "
        "and from the test split):",
    ]
    lines += [f"  - {metric}: {value:+.3f} (at step {step:,})" for metric, (step, value) in evaluation.items()]
    lines += ["", f"![learning curve]({curve})", ""]
    if note:
        lines += [note, ""]
    (SHIPPED / f"{kind}_policy.md").write_text("\n".join(lines))
    return {
        "sha256": digest,
        "bytes": target.stat().st_size,
        "card": f"{kind}_policy.md",
        "frames": meta.get("frames"),
        "updates": meta.get("updates"),
        "command": command,
        "evaluation": {metric: value for metric, (_, value) in evaluation.items()},
    }


def _copy_export(run: Path, name: str, kind: str) -> tuple[dict, Path, str, str]:
    """Copy a run's export ``name`` and its learning curve into the package: the export's metadata, the shipped
    file, its SHA-256 and the command that trained it."""
    source = run / name
    meta = torch.load(source, map_location="cpu", weights_only=False).get("meta", {})
    target = SHIPPED / name
    shutil.copyfile(source, target)
    shutil.copyfile(run / "learning_curve.png", SHIPPED / f"{kind}_learning_curve.png")
    return meta, target, sha256(target), " ".join([f"mssearch train {kind}", *_overrides(run)])


def _write_card(kind: str, lines: list[str], note: str, target: Path, command: str, evaluation: dict) -> dict:
    """The card ``<kind>_policy.md`` (``lines``, the learning curve, ``note``) and the file's manifest entry."""
    lines = [*lines, "", f"![learning curve]({kind}_learning_curve.png)", ""]
    if note:
        lines += [note, ""]
    (SHIPPED / f"{kind}_policy.md").write_text("\n".join(lines))
    return {
        "sha256": sha256(target),
        "bytes": target.stat().st_size,
        "card": f"{kind}_policy.md",
        "command": command,
        "evaluation": evaluation,
    }


def ship_grasp(run: Path, data_commands: list[str], note: str) -> dict:
    """The grasp-quality network of a ``mssearch train grasp`` run: weights, learning curve and a card with the
    data, the held-out metrics (the network's AUC beside the analytic quality's) and the calibration."""
    import pandas as pd

    meta, target, digest, command = _copy_export(run, GRASP_FILE, "grasp")
    metrics = meta.get("metrics", {})
    nan = float("nan")
    calibration = pd.read_csv(run / "calibration.csv")
    calibration["bin"] = [f"{b / 10:.1f}-{(b + 1) / 10:.1f}" for b in calibration["bin"]]  # grasp_train's 10 bins
    calibration = calibration.rename(columns={"bin": "predicted P(lift)", "predicted": "mean predicted"})
    lines = [
        f"# Model card: `{GRASP_FILE}` (grasp-quality network, the GQ-CNN of Dex-Net 2.0 learned from physics)",
        "",
        f"- **SHA-256**: `{digest}` ({target.stat().st_size:,} bytes)",
        f"- **Trained by**: `{command}`",
        "- **Data collected by**: " + "; ".join(f"`{item}`" for item in data_commands),
        f"- **Data**: {meta.get('candidates', '?'):,} executed candidates ({meta.get('positives', '?'):,} lifted), "
        f"{meta.get('held_out', '?'):,} of them held out (heap seeds divisible by 5, never trained on)",
        f"- **Held-out ROC AUC**: network {metrics.get('valid_auc', nan):.3f}, analytic planner's quality on "
        f"the same candidates {metrics.get('analytic_auc', nan):.3f} (epoch {int(metrics.get('epoch', 0))}, "
        "selected on the next line's rate)",
        f"- **Held-out lift rate of the first-ranked candidate per object and state**: network "
        f"{metrics.get('valid_best_lift', nan):.3f}, analytic quality {metrics.get('analytic_best_lift', nan):.3f}",
        "- **Calibration** (held-out candidates per bin of predicted P(lift)):",
        "",
        calibration.to_markdown(index=False, floatfmt=".3f"),
    ]
    evaluation = {key: value for key, value in metrics.items() if key != "epoch"}
    return _write_card("grasp", lines, note, target, command, evaluation)


def ship_selection(run: Path, data_commands: list[str], note: str) -> dict:
    """The pair Q-network of a ``mssearch train selection`` run (setup 5): weights, learning curve and a card with
    the data, the recipe and the held-out metrics; the validation benchmark goes into ``note``."""
    meta, target, digest, command = _copy_export(run, SELECTION_FILE, "selection")
    metrics = meta.get("metrics", {})
    train = meta.get("config", {}).get("selection_train", {})
    nan = float("nan")
    lines = [
        f"# Model card: `{SELECTION_FILE}` (setup 5: learned selection of object and action over all visible objects)",
        "",
        f"- **SHA-256**: `{digest}` ({target.stat().st_size:,} bytes)",
        f"- **Trained by**: `{command}`",
        "- **Data collected by**: " + "; ".join(f"`{item}`" for item in data_commands),
        f"- **Data**: {meta.get('episodes', '?'):,} episodes, {meta.get('transitions', '?'):,} transitions "
        f"({meta.get('held_out', '?'):,} held out: heap seeds divisible by 5), {meta.get('demonstrated', '?'):,} "
        "with a heuristic demonstration",
        f"- **Recipe**: DQfD-style offline pair DQN, batch {train.get('batch_size')}, lr {train.get('lr')}, weight "
        f"decay {train.get('weight_decay')}, gamma {train.get('gamma')}, {train.get('n_step')}-step returns, tau "
        f"{train.get('tau')}, margin {train.get('margin')} at weight {train.get('margin_weight')}; the weights of "
        f"update {int(metrics.get('updates', 0)):,} of {train.get('updates'):,}, the lowest held-out loss",
        f"- **Held out at that update**: TD loss {metrics.get('valid_loss_td', nan):.2f} (train "
        f"{metrics.get('train_loss_td', nan):.2f}); greedy pair = the heuristic's in "
        f"{metrics.get('valid_agreement', nan):.1%} of the states (train {metrics.get('train_agreement', nan):.1%})",
    ]
    evaluation = {key: value for key, value in metrics.items() if key != "updates"}
    return _write_card("selection", lines, note, target, command, evaluation)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--push", type=Path)
    parser.add_argument("--asp", type=Path)
    parser.add_argument("--push-history", type=Path, nargs="*", default=[])
    parser.add_argument("--asp-history", type=Path, nargs="*", default=[])
    parser.add_argument("--note-push", default="")
    parser.add_argument("--note-asp", default="")
    parser.add_argument("--grasp", type=Path, help="a 'mssearch train grasp' run dir")
    parser.add_argument("--grasp-data", nargs="*", default=[], help="the commands that collected its data")
    parser.add_argument("--note-grasp", default="")
    parser.add_argument("--selection", type=Path, help="a 'mssearch train selection' run dir")
    parser.add_argument("--selection-data", nargs="*", default=[], help="the commands that collected its data")
    parser.add_argument("--note-selection", default="")
    args = parser.parse_args()
    SHIPPED.mkdir(exist_ok=True)
    manifest = json.loads(MANIFEST.read_text()) if MANIFEST.is_file() else {}
    if args.push:
        manifest[PUSH_FILE] = ship("push", args.push, args.push_history, args.note_push)
    if args.asp:
        manifest[ASP_FILE] = ship("asp", args.asp, args.asp_history, args.note_asp)
    if args.grasp:
        manifest[GRASP_FILE] = ship_grasp(args.grasp, args.grasp_data, args.note_grasp)
    if args.selection:
        manifest[SELECTION_FILE] = ship_selection(args.selection, args.selection_data, args.note_selection)
    MANIFEST.write_text(json.dumps(manifest, indent=2) + "\n")
    print(json.dumps({name: entry["sha256"] for name, entry in manifest.items()}, indent=2))


if __name__ == "__main__":
    main()

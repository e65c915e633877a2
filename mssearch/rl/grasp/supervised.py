"""``mssearch train grasp``: grasp candidates labelled in physics (``grasp_data.py``), then a grasp-quality network
fitted to them (plain PyTorch supervised learning: binary cross-entropy on P(lift)).

The run collects shard ``grasp_data.shard`` into ``<run dir>/data/shard_<n>`` (resumable: run again into the same
``hydra.run.dir``) and trains on it and on every shard below ``grasp_train.data`` (more shards, e.g. from a Hydra
multirun of ``mssearch train grasp grasp_train.epochs=0 grasp_data.shard=0,1,...``, or packed shards,
``*labels.npz``, whose crops are rendered again first: ``labels.py``). Candidates of every fifth heap
seed are held out (``seed % 5 == 0``), so validation heaps are never trained on. Only executed candidates count (a
grasp the primitive refused for reach or the bin walls has no physics outcome). Augmentation: a crop mirrored
about the closing axis, or turned by 180° (the hand is symmetric), is the same grasp.

Writes ``grasp_policy.pt`` (weights and metadata, kind ``mssearch-grasp-policy``), ``metrics.csv`` (per epoch:
losses, held-out ROC AUC of the network and of the analytic planner's quality on the same candidates, and the lift
rate of the candidate each ranks first per object and state: what a planner taking its best grasp would lift),
``calibration.csv`` and ``learning_curve.png``. The exported weights are those of the epoch marked ``selected`` in
``metrics.csv`` (see :func:`fit`); ``calibration.csv`` is theirs, before and after Platt scaling
(:func:`fit_calibration`, on the held-out candidates): the exported temperature and bias make the plug-in's quality
a calibrated P(lift) (``meta.temperature``, ``meta.bias``; a network exported without them keeps 1 and 0).
"""

from __future__ import annotations

import copy
import hashlib
import logging
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from mssearch.config import ConfigError, GraspTrainConfig
from mssearch.io import atomic_write_text, output_dir
from mssearch.policies.learned.checkpoints import GRASP_KIND
from mssearch.policies.learned.networks import GraspQualityNetwork
from mssearch.rl.common.curves import plot_fit
from mssearch.rl.common.files import save_atomic
from mssearch.rl.common.offline import FitLog
from mssearch.rl.grasp.labels import MANIFEST, collect_shard, listed_parts, packed_files, unpack_shard
from mssearch.seeds import Split, split_of
from mssearch.spec import Experiment

log = logging.getLogger(__name__)
EXPORT = "grasp_policy.pt"
HOLD_OUT = 5  # candidates of heap seeds divisible by this are held out


def load_shards(folders: list[Path]) -> dict[str, np.ndarray]:
    """Every part listed in the manifests found in ``folders`` (shard folders, or any folders below which they lie,
    e.g. a multirun's sweep dir), as one set of arrays with each candidate's heap seed; only executed candidates.
    A shard reached twice is read once."""
    shards = sorted({manifest.parent.resolve() for folder in map(Path, folders) for manifest in folder.rglob(MANIFEST)})
    columns: dict[str, list[np.ndarray]] = {}
    for shard in shards:
        for entry in listed_parts(shard):
            if split_of(int(entry["seed"])) is not Split.train:
                raise ConfigError(
                    f"{shard}: a part of heap seed {entry['seed']}, outside the train split; the grasp network "
                    "learns from train-split heaps only"
                )
            with np.load(shard / entry["part"]) as part:
                keep = part["executed"]
                for key in ("crop", "opening", "depth", "analytic", "lifted", "is_target", "object"):
                    columns.setdefault(key, []).append(part[key][keep])
                # Parts written before tilted candidates existed hold top-down grasps only.
                tilt = part["tilt"][keep] if "tilt" in part.files else np.zeros((int(keep.sum()), 2), np.float32)
                columns.setdefault("tilt", []).append(tilt)
                # Parts written before candidates had a source: say so rather than guess.
                source = part["source"][keep] if "source" in part.files else np.full(int(keep.sum()), "unknown")
                columns.setdefault("source", []).append(source.astype("<U8"))
                columns.setdefault("seed", []).append(np.full(int(keep.sum()), entry["seed"]))
    if not columns:
        return {}
    return {key: np.concatenate(values) for key, values in columns.items()}


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """The ROC AUC of ``scores`` for boolean ``labels`` (the Mann-Whitney statistic; ties count one half); NaN
    without both classes. By hand: two lines of pandas, where scikit-learn would be a dependency for one call."""
    labels = np.asarray(labels, bool)
    positives, negatives = int(labels.sum()), int((~labels).sum())
    if positives == 0 or negatives == 0:
        return float("nan")
    ranks = pd.Series(np.asarray(scores, float)).rank().to_numpy()
    return float((ranks[labels].sum() - positives * (positives + 1) / 2) / (positives * negatives))


def best_of_group_lift(scores: np.ndarray, labels: np.ndarray, groups: np.ndarray) -> float:
    """The lift rate of the candidate each group's ``scores`` rank first (the first of equal ones), over the groups
    (one group: one object in one state): what a planner that takes its best-scored grasp would lift, where the AUC
    measures ranking over all candidates. NaN without groups."""
    frame = pd.DataFrame({"score": np.asarray(scores, float), "lifted": np.asarray(labels, bool), "group": groups})
    if frame.empty:
        return float("nan")
    best = frame.loc[frame.groupby("group", sort=False)["score"].idxmax()]
    return float(best["lifted"].mean())


def calibration(probabilities: np.ndarray, labels: np.ndarray, bins: int = 10) -> pd.DataFrame:
    """Per bin of predicted probability: candidates, mean prediction, observed lift rate."""
    frame = pd.DataFrame({"predicted": probabilities, "lifted": np.asarray(labels, float)})
    frame["bin"] = np.minimum((frame["predicted"] * bins).astype(int), bins - 1)
    table = frame.groupby("bin").agg(
        candidates=("lifted", "size"), predicted=("predicted", "mean"), lifted=("lifted", "mean")
    )
    return table.reset_index()


def fit_calibration(logits: np.ndarray, labels: np.ndarray) -> tuple[float, float]:
    """Platt scaling (Platt 1999; temperature scaling, Guo et al. 2017, with a bias): the T > 0 and b that minimise
    the binary cross-entropy of ``sigmoid(logits / T + b)`` on held-out candidates, so that P(lift) means what it
    says; fitted as (log T, b) by L-BFGS (torch). The bias corrects a network that over- or under-predicts at every
    confidence, which a temperature alone cannot. The ranking, hence the chosen grasp, is unchanged; (1.0, 0.0)
    without both classes."""
    labels = np.asarray(labels, bool)
    if len(labels) == 0 or labels.all() or not labels.any():
        return 1.0, 0.0
    z = torch.as_tensor(np.asarray(logits, np.float64))
    y = torch.as_tensor(labels.astype(np.float64))
    log_t = torch.zeros((), dtype=torch.float64, requires_grad=True)
    bias = torch.zeros((), dtype=torch.float64, requires_grad=True)
    optimizer = torch.optim.LBFGS([log_t, bias], lr=0.5, max_iter=200, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        optimizer.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(z / log_t.exp() + bias, y)
        loss.backward()
        return loss

    optimizer.step(closure)
    return float(log_t.detach().exp()), float(bias.detach())


def augment(crops: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Each crop mirrored about the closing axis (its rows' order reversed) and/or turned by 180°, at random."""
    return augment_grasps(crops, None, generator)[0]


def augment_grasps(
    crops: torch.Tensor, grasp: torch.Tensor | None, generator: torch.Generator
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """:func:`augment`, and the grasps' approach with it (columns 2 and 3: the tilt about and across the closing
    axis): the mirror negates the lean across the rows (about the closing axis), the half turn both leans."""
    mirror = torch.rand(len(crops), generator=generator) < 0.5
    turn = torch.rand(len(crops), generator=generator) < 0.5
    crops = torch.where(mirror[:, None, None, None], crops.flip(-2), crops)
    crops = torch.where(turn[:, None, None, None], crops.flip(-2, -1), crops)
    if grasp is not None and grasp.shape[1] == 4:
        about = torch.where(mirror ^ turn, -grasp[:, 2], grasp[:, 2])
        across = torch.where(turn, -grasp[:, 3], grasp[:, 3])
        grasp = torch.cat([grasp[:, :2], about[:, None], across[:, None]], dim=1)
    return crops, grasp


def _tensors(
    data: dict[str, np.ndarray], index: np.ndarray, approach: bool = False
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    crops = torch.from_numpy(data["crop"][index].astype(np.float32))
    columns = [data["opening"][index][:, None], data["depth"][index][:, None]]
    if approach:
        columns.append(data["tilt"][index])
    grasp = torch.from_numpy(np.concatenate(columns, axis=1).astype(np.float32))
    return crops, grasp, torch.from_numpy(data["lifted"][index].astype(np.float32))


def fit(
    data: dict[str, np.ndarray], settings: GraspTrainConfig, seed: int = 0
) -> tuple[GraspQualityNetwork, pd.DataFrame]:
    """Fit a network to the held-in candidates of ``data``; per epoch the losses and the held-out ROC AUC of the
    network beside the analytic quality's. Returns the weights of the epoch whose first-ranked held-out candidates
    lift most often (``valid_best_lift``, ties: the earlier epoch): that rate, not the AUC, is what the plug-in,
    which takes its best-scored grasp, turns into lifts."""
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    held_out = data["seed"] % HOLD_OUT == 0
    train_index, valid_index = np.flatnonzero(~held_out), np.flatnonzero(held_out)
    crops, grasp, lifted = _tensors(data, train_index, settings.approach)
    valid = _tensors(data, valid_index, settings.approach)
    network = GraspQualityNetwork(grasp_inputs=4 if settings.approach else 2)
    optimizer = torch.optim.Adam(network.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    loss_function = torch.nn.BCEWithLogitsLoss()
    analytic_auc = roc_auc(data["analytic"][valid_index], data["lifted"][valid_index])
    groups = np.char.add(data["seed"].astype(str), np.char.add("/", data["object"].astype(str)))[valid_index]
    analytic_best = best_of_group_lift(data["analytic"][valid_index], data["lifted"][valid_index], groups)
    history = FitLog("epoch", maximise=True)  # without held-out candidates (NaN rates): the last epoch
    for epoch in range(1, settings.epochs + 1):
        network.train()
        order = torch.randperm(len(lifted), generator=generator)
        for start in range(0, len(order), settings.batch_size):
            batch = order[start : start + settings.batch_size]
            augmented, grasps = augment_grasps(crops[batch], grasp[batch], generator)
            loss = loss_function(network(augmented, grasps), lifted[batch])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            history.record({"loss": float(loss.detach())})
        network.eval()
        with torch.no_grad():
            logits = network(valid[0], valid[1]) if len(valid_index) else torch.zeros(0)
        held_out = {
            "loss": float(loss_function(logits, valid[2])) if len(valid_index) else float("nan"),
            "auc": roc_auc(logits.numpy(), valid[2].numpy() > 0.5),
            "best_lift": best_of_group_lift(logits.numpy(), valid[2].numpy() > 0.5, groups),
        }
        history.log(
            epoch,
            held_out,
            score=lambda row: row["valid_best_lift"],
            weights=lambda: copy.deepcopy(network.state_dict()),
            also={"analytic_auc": analytic_auc, "analytic_best_lift": analytic_best},
        )
    if history.best_weights is not None:
        network.load_state_dict(history.best_weights)
    return network, history.frame()


def plot_curve(history: pd.DataFrame, path: Path) -> None:
    """The fit's losses and held-out AUC by epoch, the analytic quality's AUC beside the network's."""
    losses = [("train_loss", "train"), ("valid_loss", "held out")]
    aucs = [("valid_auc", "network"), ("analytic_auc", "analytic planner")]
    plot_fit(history, path, "epoch", [("BCE loss", "loss", losses), ("held-out ROC AUC", "AUC", aucs)])


def train_grasp(spec: Experiment) -> Path:
    """Collect this run's shard, then fit and export the network (see the module docstring)."""
    folder = output_dir()
    shard = collect_shard(spec, folder / "data" / f"shard_{spec.grasp_data.shard}")
    # Packed shards (kept in git, or brought back from another machine) are unpacked into the run dir first, each
    # into a folder named by its content (resumable: a second run renders nothing again).
    unpacked = [
        unpack_shard(spec, path, folder / "data" / "unpacked" / hashlib.sha256(path.read_bytes()).hexdigest()[:12])
        for path in packed_files(spec.grasp_train.data)
    ]
    data = load_shards([shard, *map(Path, spec.grasp_train.data), *unpacked])
    if not data or spec.grasp_train.epochs == 0:
        log.info("collected %s; no network trained (grasp_train.epochs=0 or no data)", shard)
        return folder
    network, history = fit(data, spec.grasp_train, spec.train.seed)
    atomic_write_text(folder / "metrics.csv", history.to_csv(index=False))
    held_out = data["seed"] % HOLD_OUT == 0
    crops, grasp, lifted = _tensors(data, np.flatnonzero(held_out), spec.grasp_train.approach)
    with torch.no_grad():
        logits = network(crops, grasp).numpy() if len(lifted) else np.zeros(0)
    temperature, bias = fit_calibration(logits, lifted.numpy() > 0.5)
    raw = calibration(1.0 / (1.0 + np.exp(-logits)), lifted.numpy() > 0.5).assign(temperature=1.0, bias=0.0)
    scaled = calibration(1.0 / (1.0 + np.exp(-(logits / temperature + bias))), lifted.numpy() > 0.5)
    table = pd.concat([raw, scaled.assign(temperature=temperature, bias=bias)])
    atomic_write_text(folder / "calibration.csv", table.to_csv(index=False))
    plot_curve(history, folder / "learning_curve.png")
    last = history[history["selected"]].iloc[0].drop("selected").to_dict()
    meta = {
        "candidates": int(len(data["lifted"])),
        "positives": int(data["lifted"].sum()),
        "held_out": int(held_out.sum()),
        # P(lift) = sigmoid(logit / temperature + bias), fitted on the held-out candidates
        "temperature": temperature,
        "bias": bias,
        "tilted": {"samples": spec.grasp_train.tilted_samples, "max_deg": spec.grasp_data.max_tilt_deg}
        if spec.grasp_train.approach
        else {},
        "metrics": {key: float(value) for key, value in last.items()},
        "config": spec.as_dict(),
    }
    save_atomic({"kind": GRASP_KIND, "network": network.state_dict(), "meta": meta}, folder / EXPORT)
    log.info(
        "trained on %d candidates (%d lifted); held-out AUC %.3f (analytic %.3f); %s in %s",
        meta["candidates"],
        meta["positives"],
        last["valid_auc"],
        last["analytic_auc"],
        EXPORT,
        folder,
    )
    return folder

"""``mssearch train selection``: the learned selection of setup 5, DQN over the set of (object, action) pairs.

The run collects shard ``selection_data.shard`` into ``<run dir>/data/shard_<n>`` (``selection_data.py``: episodes
on train seeds, every step's observation of every visible object; resumable) and fits the pair Q-network on it and
on every episode file below ``selection_train.data`` (more shards from a Hydra multirun of ``mssearch train
selection selection_train.updates=0 selection_data.shard=0,1,...``, or ``mssearch eval ... eval.observations=true``
runs: every rollout the project runs can be reused).

The loss (:class:`PairDQNLoss`, a TorchRL ``LossModule`` whose target network ``SoftUpdate`` tracks) is DQfD's
(Hester et al. 2018) without its prioritised replay:

- n-step double-DQN TD: Q(s_t, k, a) regresses sum_{i<n} gamma^i r_{t+i} + gamma^n Q'(s_{t+n}, argmax Q(s_{t+n}));
  the max runs over the feasible pairs of *every* visible object of the next state (not one OOI's three actions,
  as the ASP's DQN of paper §V-B); terminal transitions have no bootstrap. An episode the behaviour policy ended
  while pairs were still feasible (the heuristic skipped every object) is truncated there, not terminal;
- the large-margin loss towards the demonstrator, the heuristic ASP's choice on the same state (stored beside the
  executed pair): max_(k,a) [Q(s, k, a) + m 1((k,a) != (k,a)_E)] - Q(s, (k,a)_E), so that the greedy network starts
  from the heuristic's choice and departs from it where the returns say so.

Rewards are paper Eq. 5's (+20 on success, -1 per action) with the ASP env's end cost (an episode that ends
without the target costs -1 for every action left of ``selection_data.max_actions``). Heap seeds divisible by 5 are
held out: ``metrics.csv`` reports the held-out TD loss and how often the greedy pair is the heuristic's there.
Writes ``selection_policy.pt`` (kind ``mssearch-selection-policy``), ``checkpoint.pt`` every
``selection_train.checkpoint_every`` updates (run again into the same dir, or ``train.resume=PATH``, to resume),
``metrics.csv`` and ``learning_curve.png``. The exported weights are those of the logged update with the lowest
held-out loss (``selected`` in ``metrics.csv``).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModule
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.objectives import LossModule, SoftUpdate

from mssearch.config import ConfigError, SelectionTrainConfig
from mssearch.eval.observations import load_episodes
from mssearch.io import atomic_write_text, output_dir
from mssearch.policies.learned.checkpoints import SELECTION_KIND
from mssearch.policies.learned.selection import selection_network
from mssearch.rl.asp.demonstrations import FAILED_STOPS, HOLD_OUT, large_margin
from mssearch.rl.common.curves import plot_fit
from mssearch.rl.common.files import load_checkpoint, save_atomic
from mssearch.rl.common.offline import FitLog
from mssearch.rl.selection.data import collect_shard
from mssearch.spec import Experiment

log = logging.getLogger(__name__)
EXPORT, CHECKPOINT = "selection_policy.pt", "checkpoint.pt"
SUCCESS_REWARD, STEP_REWARD = 20.0, -1.0


def transitions(episode: dict, gamma: float, n_step: int, budget: int) -> list[dict]:
    """The n-step transitions of one episode (module docstring): for each row with an executed pair, its return,
    the row it bootstraps from (-1: terminal) and the discount of that bootstrap."""
    chosen, success = episode["chosen"], episode["success"]
    stop, rows = episode["record"]["stop"], len(chosen)
    rewards, terminal = np.full(rows, STEP_REWARD), np.zeros(rows, bool)
    for row in range(rows):
        if chosen[row] < 0:
            continue
        taken = int(np.count_nonzero(chosen[: row + 1] >= 0))
        last = row + 1 >= rows or chosen[row + 1] < 0
        if success[row]:
            rewards[row], terminal[row] = SUCCESS_REWARD, True
        elif last:
            dead_end = row + 1 >= rows or not episode["feasible"][row + 1].any()
            if stop == "max_actions" or stop in FAILED_STOPS and dead_end:
                terminal[row] = True
            if stop in FAILED_STOPS and dead_end:
                rewards[row] += STEP_REWARD * max(0, budget - taken)
    result = []
    for row in range(rows):
        if chosen[row] < 0:
            continue
        total, discount, bootstrap = 0.0, 1.0, -1
        for step in range(n_step):
            here = row + step
            total += discount * rewards[here]
            discount *= gamma
            if terminal[here]:
                bootstrap = -1
                break
            bootstrap = here + 1
            if here + 1 >= rows or chosen[here + 1] < 0:
                break
        result.append(
            {
                "row": row,
                "next": bootstrap,
                "return": total,
                "discount": discount if bootstrap >= 0 else 0.0,
                "chosen": int(chosen[row]),
                "heuristic": int(episode["heuristic"][row]),
            }
        )
    return result


class Dataset:
    """The stored states as one padded table (float16 images) and their transitions, split by heap seed."""

    def __init__(self, episodes: list[dict], train: SelectionTrainConfig, budget: int) -> None:
        objects = max(int(e["present"].shape[1]) for e in episodes)
        count = sum(len(e["chosen"]) for e in episodes)
        self.image = torch.zeros((count, objects, 2, 40, 40), dtype=torch.float16)
        self.scalars = torch.zeros((count, objects, 5))
        self.feasible = torch.zeros((count, objects, 2), dtype=torch.bool)
        self.present = torch.zeros((count, objects), dtype=torch.bool)
        rows: list[dict] = []
        offset = 0
        for episode in episodes:
            size, width = len(episode["chosen"]), episode["present"].shape[1]
            self.image[offset : offset + size, :width] = torch.from_numpy(episode["image"])
            self.scalars[offset : offset + size, :width] = torch.from_numpy(episode["scalars"])
            self.feasible[offset : offset + size, :width] = torch.from_numpy(episode["feasible"])
            self.present[offset : offset + size, :width] = torch.from_numpy(episode["present"])
            held_out = int(episode["record"]["seed"]) % HOLD_OUT == 0
            for item in transitions(episode, train.gamma, train.n_step, budget):
                item["row"] += offset
                item["next"] = item["next"] + offset if item["next"] >= 0 else -1
                item["held_out"] = held_out
                rows.append(item)
            offset += size
        table = pd.DataFrame(rows)
        self.table = table
        self.train = self._tensordict(table[~table["held_out"]])
        self.held_out = self._tensordict(table[table["held_out"]])
        self.episodes = len(episodes)

    @staticmethod
    def _tensordict(rows: pd.DataFrame) -> TensorDict:
        return TensorDict(
            {
                "row": torch.tensor(rows["row"].to_numpy(), dtype=torch.long),
                "next_row": torch.tensor(rows["next"].to_numpy(), dtype=torch.long),
                "return": torch.tensor(rows["return"].to_numpy(), dtype=torch.float32),
                "discount": torch.tensor(rows["discount"].to_numpy(), dtype=torch.float32),
                "chosen": torch.tensor(rows["chosen"].to_numpy(), dtype=torch.long),
                "heuristic": torch.tensor(rows["heuristic"].to_numpy(), dtype=torch.long),
            },
            batch_size=[len(rows)],
        )

    def states(self, batch: TensorDictBase) -> TensorDictBase:
        """``batch`` with the states of its rows and of their bootstrap rows (a terminal one reads row 0, unused:
        its discount is 0)."""
        row, after = batch["row"], batch["next_row"].clamp(min=0)
        for prefix, rows in (((), row), (("next",), after)):
            batch.set((*prefix, "image"), self.image[rows].float())
            batch.set((*prefix, "scalars"), self.scalars[rows])
            batch.set((*prefix, "feasible"), self.feasible[rows])
            batch.set((*prefix, "present"), self.present[rows])
        return batch


def pair_values(
    network: TensorDictModule, image: torch.Tensor, scalars: torch.Tensor, present: torch.Tensor
) -> torch.Tensor:
    """(B, K*2) values of every (object, action) pair: object k's grasp at 2k, its push at 2k + 1. Only the
    ``present`` objects go through the network (a padded slot reads 0; no pair of it is feasible)."""
    values = torch.zeros((*present.shape, 2))
    if present.any():
        inputs = TensorDict({"image": image[present], "scalars": scalars[present]}, batch_size=[int(present.sum())])
        values[present] = network(inputs)["pair_value"]
    return values.reshape(image.shape[0], -1)


def _next_state(batch: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The bootstrap states' images, scalars and present objects; a terminal transition's (discount 0) count as
    empty, so that no network runs on them."""
    live = (batch["discount"] > 0)[:, None]
    return batch["next", "image"], batch["next", "scalars"], batch["next", "present"] & live


class PairDQNLoss(LossModule):
    """The loss of the module docstring over a batch from :meth:`Dataset.states`; the target network is this
    module's ``target_value_network_params`` (``SoftUpdate`` moves it)."""

    value_network: TensorDictModule
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams

    def __init__(self, network: TensorDictModule, margin: float, margin_weight: float) -> None:
        super().__init__()
        self.convert_to_functional(network, "value_network", create_target_params=True)
        self.margin, self.margin_weight = margin, margin_weight

    def forward(self, batch: TensorDictBase) -> TensorDict:
        feasible = batch["feasible"].reshape(len(batch), -1)
        with self.value_network_params.to_module(self.value_network):
            values = pair_values(self.value_network, batch["image"], batch["scalars"], batch["present"])
        predicted = values.gather(1, batch["chosen"][:, None])[:, 0]
        with torch.no_grad():
            next_feasible = batch["next", "feasible"].reshape(len(batch), -1)
            with self.value_network_params.data.to_module(self.value_network):
                online = pair_values(self.value_network, *_next_state(batch))
            best = online.masked_fill(~next_feasible, -torch.inf).argmax(1, keepdim=True)
            with self.target_value_network_params.to_module(self.value_network):
                target = pair_values(self.value_network, *_next_state(batch))
            bootstrap = torch.where(next_feasible.any(1), target.gather(1, best)[:, 0], torch.zeros(()))
            expected = batch["return"] + batch["discount"] * bootstrap
        td = torch.nn.functional.mse_loss(predicted, expected)
        demonstrated = batch["heuristic"] >= 0
        margin = torch.zeros(())
        if demonstrated.any():
            expert = batch["heuristic"][demonstrated]
            margin = large_margin(values[demonstrated], expert, self.margin, feasible[demonstrated])
        agree = values.detach().masked_fill(~feasible, -torch.inf).argmax(1) == batch["heuristic"]
        return TensorDict(
            {
                "loss": td + self.margin_weight * margin,
                "loss_td": td.detach(),
                "loss_margin": margin.detach(),
                "agreement": agree[demonstrated].float().mean() if demonstrated.any() else torch.zeros(()),
            },
            batch_size=[],
        )


def make_network() -> TensorDictModule:
    return TensorDictModule(selection_network(), in_keys=["image", "scalars"], out_keys=["pair_value"])


class Learner:
    """A fresh pair Q-network with its loss, Adam and the target network's soft update: one :meth:`update` per
    batch (what :func:`fit` runs and ``mssearch bench selection`` times)."""

    def __init__(self, train: SelectionTrainConfig) -> None:
        self.loss = PairDQNLoss(make_network(), train.margin, train.margin_weight)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=train.lr, weight_decay=train.weight_decay)
        self.updater = SoftUpdate(self.loss, tau=train.tau)

    def update(self, batch: TensorDictBase) -> dict[str, float]:
        out = self.loss(batch)
        self.optimizer.zero_grad()
        out["loss"].backward()
        self.optimizer.step()
        self.updater.step()
        return {key: float(value.detach()) for key, value in out.items()}


def fit(
    data: Dataset, train: SelectionTrainConfig, folder: Path, resume: str | None = None
) -> tuple[torch.nn.Module, pd.DataFrame]:
    """Fit the pair Q-network (module docstring); checkpoints into ``folder``, resumed from ``resume``. Returns the
    weights at the logged update with the lowest held-out loss (TD + margin; ``selected`` in the history): with a
    few thousand transitions of up to 20 objects each, the TD fit overfits the crops within a few epochs, and the
    held-out loss says when."""
    torch.manual_seed(train.seed)
    learner = Learner(train)
    loss, optimizer = learner.loss, learner.optimizer
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(len(data.train)), batch_size=train.batch_size)
    buffer.extend(data.train)
    history, start = FitLog("updates"), 0
    if resume:
        checkpoint = load_checkpoint(resume)
        loss.load_state_dict(checkpoint["loss"])
        optimizer.load_state_dict(checkpoint["optimizer"])
        history.rows, start, best = checkpoint["history"], checkpoint["updates"], checkpoint["best"]
        if best is not None and "loss" in best:  # a checkpoint of an earlier version: its best row's names
            best = {"score": best["loss"], "at": best["updates"], "weights": best["weights"]}
        history.best = best
        torch.set_rng_state(checkpoint["rng"])
    for update in range(start, train.updates):
        history.record(learner.update(data.states(buffer.sample())))
        done = update + 1
        if done % train.log_every == 0 or done == train.updates:
            history.log(
                done,
                held_out_metrics(loss, data),
                score=lambda row: row.get("valid_loss", 0.0),
                weights=lambda: _online_weights(loss),
            )
        if done % train.checkpoint_every == 0 or done == train.updates:
            save_atomic(
                {
                    "kind": "mssearch-selection-checkpoint",
                    "loss": loss.state_dict(),
                    "optimizer": optimizer.state_dict(),
                    "updates": done,
                    "history": history.rows,
                    "best": history.best,
                    "rng": torch.get_rng_state(),
                },
                folder / CHECKPOINT,
            )
    exported = selection_network()
    exported.load_state_dict(history.best_weights if history.best is not None else _online_weights(loss))
    return exported, history.frame()


def _online_weights(loss: PairDQNLoss) -> dict[str, torch.Tensor]:
    """The online Q-network's weights, as the plug-in's network names them."""
    with loss.value_network_params.to_module(loss.value_network):
        return {key: value.detach().clone() for key, value in loss.value_network.module.state_dict().items()}


@torch.no_grad()
def held_out_metrics(loss: PairDQNLoss, data: Dataset, batch: int = 256) -> dict[str, float]:
    """TD loss, margin loss and agreement with the heuristic on the held-out transitions (all of them)."""
    if not len(data.held_out):
        return {}
    totals: dict[str, float] = {}
    for start in range(0, len(data.held_out), batch):
        part = data.states(data.held_out[start : start + batch].clone())
        for key, value in loss(part).items():
            totals[key] = totals.get(key, 0.0) + float(value) * len(part)
    return {key: value / len(data.held_out) for key, value in totals.items()}


def plot_curve(history: pd.DataFrame, path: Path) -> None:
    """The fit's n-step TD loss and its agreement with the heuristic, train and held out, by update."""
    losses = [("train_loss_td", "TD (train)"), ("valid_loss_td", "TD (held out)")]
    agreement = [("train_agreement", "train"), ("valid_agreement", "held out")]
    plot_fit(
        history,
        path,
        "updates",
        [("n-step TD loss", "loss", losses), ("greedy pair = the heuristic's", "share", agreement)],
    )


def train_selection(spec: Experiment) -> Path:
    """Collect this run's shard, then fit and export the network (see the module docstring)."""
    folder = output_dir()
    shard = collect_shard(spec, folder / "data" / f"shard_{spec.selection_data.shard}")
    train = spec.selection_train
    if train.updates == 0:
        log.info("collected %s; no network trained (selection_train.updates=0)", shard)
        return folder
    episodes = load_episodes([shard, *map(Path, train.data)])
    if not episodes:
        raise ConfigError(f"no stored episodes below {shard} or selection_train.data={list(train.data)}")
    data = Dataset(episodes, train, spec.selection_data.max_actions)
    resume = spec.train.resume or (str(folder / CHECKPOINT) if (folder / CHECKPOINT).is_file() else None)
    if spec.train.threads:
        torch.set_num_threads(spec.train.threads)
    network, history = fit(data, train, folder, resume)
    atomic_write_text(folder / "metrics.csv", history.to_csv(index=False))
    plot_curve(history, folder / "learning_curve.png")
    meta = {
        "episodes": data.episodes,
        "transitions": len(data.table),
        "held_out": int(data.table["held_out"].sum()),
        "demonstrated": int((data.table["heuristic"] >= 0).sum()),
        "metrics": {key: float(value) for key, value in history[history["selected"]].iloc[0].items()},
        "config": spec.as_dict(),
    }
    save_atomic({"kind": SELECTION_KIND, "network": network.state_dict(), "meta": meta}, folder / EXPORT)
    log.info("trained on %d transitions of %d episodes; %s in %s", len(data.table), data.episodes, EXPORT, folder)
    return folder

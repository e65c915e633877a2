"""Demonstrations for the ASP's DQN (``mssearch train asp dqn.demonstrations=[...]``): the paper's ASP (§V) fitted
DQfD-style (Hester et al. 2018) on stored episodes before, or instead of, online training in the ASP env.

Every episode the recorder stored (``mssearch eval ... eval.observations=true``, or the data of ``mssearch train
selection``; ``mssearch/eval/observations.py``) holds, per observed scene, the ASP observation of paper §V-A of
every visible object in the ranking's order, which of its primitives are feasible, and the executed (object, action)
pair. In the ASP sub-POMDP (``mssearch/rl/asp/env.py``) a scene whose executed pair is (the j-th ranked object, a)
was j skips, then a. So the episodes are ASP trajectories, whichever policy played them:

- **the chain**: those steps in order, rewards as in the env (paper Eq. 5: +20 on success, -1 a step; the env's
  end cost when the episode ends without the target), turned into n-step transitions (``dqn.n_step``; TorchRL's
  TD0 estimator discounts a bootstrap by ``gamma ** steps_to_next_obs``). An episode the rollout ended with every
  object skipped (``no_action``) ends in a chain of skips over the last scene's objects; one cut at its action
  budget bootstraps from the last scene;
- **infeasible choices, counterfactual but exact**: for each object the chain visits, each primitive the planner
  found infeasible: reward -10 and the move to the next ranked object (the env's rule; no physics is involved, so
  the outcome is known without running it);
- **the demonstrator**: on every transition's observation, the heuristic ASP's choice from its q_grasp and q_push
  (its thresholds, ``policies/setups.heuristic_asp``): the large-margin loss max_a [Q(s, a) + m 1(a != a_E)] -
  Q(s, a_E) (``dqn.margin``, weight ``dqn.margin_weight``) keeps the greedy choice at the heuristic's where the
  returns do not say otherwise.

The TD part is TorchRL's ``DQNLoss`` (double DQN, the target network moved by ``SoftUpdate``), the trainer's own;
the margin is added to it. Episodes of heap seeds divisible by 5 are held out; the pretraining logs their TD loss
and how often the greedy action is the heuristic's, and keeps the weights of the lowest held-out TD loss.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from mssearch.config import ConfigError, DqnConfig
from mssearch.eval.observations import load_episodes
from mssearch.policies.hierarchy import ACTIONS, HeuristicAsp
from mssearch.rl.asp.env import INFEASIBLE_REWARD, STEP_REWARD, SUCCESS_REWARD
from mssearch.rl.common.offline import FitLog

log = logging.getLogger(__name__)
HOLD_OUT = 5  # episodes of heap seeds divisible by this are held out
# Pretraining is logged, and the held-out TD loss checked, this many times (every 200 of the default 3,000 updates).
PRETRAIN_LOGS = 15
FAILED_STOPS = ("target_left_bin", "no_action", "sim_fault")
SKIP, GRASP, PUSH = (ACTIONS.index(name) for name in ("skip", "grasp", "push"))


def asp_steps(episode: dict, max_steps: int) -> tuple[list[dict], tuple[int, int] | None]:
    """The chain of one stored episode (module docstring): one entry per ASP step, (row, object, action, reward,
    terminal), and the (row, object) a truncated chain bootstraps from (None: it ended, or nothing to read)."""
    chosen, success, present = episode["chosen"], episode["success"], episode["present"]
    stop = episode["record"]["stop"]
    chain: list[dict] = []

    def step(row: int, position: int, action: int, reward: float) -> None:
        chain.append({"row": row, "object": position, "action": action, "reward": reward, "terminal": False})

    for row in range(len(chosen)):
        if chosen[row] >= 0:
            position, primitive = divmod(int(chosen[row]), 2)
            for skipped in range(position):
                step(row, skipped, SKIP, STEP_REWARD)
            step(row, position, (GRASP, PUSH)[primitive], SUCCESS_REWARD if success[row] else STEP_REWARD)
        elif stop == "no_action":
            for skipped in range(int(present[row].sum())):
                step(row, skipped, SKIP, STEP_REWARD)
    bootstrap = None
    if chain:
        last = chain[-1]
        if stop == "success" or stop in FAILED_STOPS:
            last["terminal"] = True
            if stop != "success":
                last["reward"] += STEP_REWARD * max(0, max_steps - len(chain))  # the env's end cost
        elif chosen[-1] < 0 and present[-1].any():
            bootstrap = (len(chosen) - 1, 0)
    return chain, bootstrap


def episode_transitions(episode: dict, dqn: DqnConfig, max_steps: int) -> list[dict]:
    """The n-step chain transitions and the counterfactual infeasible ones of one episode, as (row, object) refs:
    ``next`` is the bootstrap's (row, object) or None (terminal), ``steps`` the bootstrap's distance."""
    chain, tail = asp_steps(episode, max_steps)
    found = []
    for index, entry in enumerate(chain):
        window = chain[index : index + dqn.n_step]
        ends = next((k for k, later in enumerate(window) if later["terminal"]), None)
        window = window if ends is None else window[: ends + 1]
        after = index + len(window)
        following = None if ends is not None else (_ref(chain[after]) if after < len(chain) else tail)
        if ends is None and following is None:
            continue  # a truncated chain with nothing to bootstrap from
        found.append(
            {
                "at": _ref(entry),
                "action": entry["action"],
                "reward": sum(dqn.gamma**k * later["reward"] for k, later in enumerate(window)),
                "next": following,
                "steps": len(window),
            }
        )
    feasible, present = episode["feasible"], episode["present"]
    position_in_chain = {_ref(entry): index for index, entry in enumerate(chain)}
    for (row, position), index in sorted(position_in_chain.items()):
        last = position + 1 >= int(present[row].sum())
        for primitive, action in enumerate((GRASP, PUSH)):
            if feasible[row, position, primitive]:
                continue
            reward = INFEASIBLE_REWARD + (STEP_REWARD * max(0, max_steps - index - 1) if last else 0.0)
            found.append(
                {
                    "at": (row, position),
                    "action": action,
                    "reward": reward,
                    "next": None if last else (row, position + 1),
                    "steps": 1,
                }
            )
    return found


def _ref(entry: dict) -> tuple[int, int]:
    """A chain entry's state: (row, object)."""
    return entry["row"], entry["object"]


class Demonstrations:
    """The transitions of every stored episode below some folders, as TensorDicts in DQNLoss's layout (``image``,
    ``scalars``, one-hot ``action``, ``steps_to_next_obs``, ``next``: ``image``, ``scalars``, ``reward``, ``done``,
    ``terminated``) plus ``expert`` (the heuristic's action index), split by heap seed."""

    def __init__(self, folders: list[str | Path], dqn: DqnConfig, asp: HeuristicAsp, max_steps: int) -> None:
        episodes = load_episodes(list(folders))
        if not episodes:
            raise ConfigError(f"dqn.demonstrations={list(map(str, folders))}: no stored episodes (selection_*.npz)")
        parts: dict[bool, list[dict]] = {False: [], True: []}
        for episode in episodes:
            held_out = int(episode["record"]["seed"]) % HOLD_OUT == 0
            parts[held_out].append(self._episode(episode, dqn, asp, max_steps))
        self.train = _stack(parts[False])
        self.held_out = _stack(parts[True]) if parts[True] else None
        self.episodes = len(episodes)

    @staticmethod
    def _episode(episode: dict, dqn: DqnConfig, asp: HeuristicAsp, max_steps: int) -> dict[str, np.ndarray]:
        items = episode_transitions(episode, dqn, max_steps)
        image, scalars = episode["image"], episode["scalars"]
        at = tuple(np.array([item["at"][axis] for item in items], dtype=int) for axis in (0, 1))
        follow = [item["next"] or item["at"] for item in items]  # a terminal one reads its own state, unused
        after = tuple(np.array([ref[axis] for ref in follow], dtype=int) for axis in (0, 1))
        here = scalars[at]
        q_grasp, q_push = here[:, 2], here[:, 3]
        expert = np.array([ACTIONS.index(asp.select(None, 0, float(g), float(p))) for g, p in zip(q_grasp, q_push)])
        return {
            "image": image[at],
            "scalars": here,
            "action": np.array([item["action"] for item in items], dtype=int),
            "reward": np.array([item["reward"] for item in items], dtype=np.float32),
            "terminated": np.array([item["next"] is None for item in items], dtype=bool),
            "steps": np.array([item["steps"] for item in items], dtype=np.float32),
            "next_image": image[after],
            "next_scalars": scalars[after],
            "expert": expert.astype(int),
        }


def _stack(parts: list[dict[str, np.ndarray]]) -> TensorDict:
    joined = {key: np.concatenate([part[key] for part in parts]) for key in parts[0]}
    count = len(joined["action"])
    terminated = torch.from_numpy(joined["terminated"])[:, None]
    return TensorDict(
        {
            "image": torch.from_numpy(joined["image"]).to(torch.float16),
            "scalars": torch.from_numpy(joined["scalars"]).float(),
            "action": torch.nn.functional.one_hot(torch.from_numpy(joined["action"]), len(ACTIONS)).bool(),
            "expert": torch.from_numpy(joined["expert"]),
            "steps_to_next_obs": torch.from_numpy(joined["steps"])[:, None],
            "next": {
                "image": torch.from_numpy(joined["next_image"]).to(torch.float16),
                "scalars": torch.from_numpy(joined["next_scalars"]).float(),
                "reward": torch.from_numpy(joined["reward"])[:, None],
                "done": terminated.clone(),
                "terminated": terminated,
            },
        },
        batch_size=[count],
    )


def as_float(batch: TensorDictBase) -> TensorDictBase:
    """A batch with its float16 images as float32 (the network's input type)."""
    batch.set("image", batch["image"].float())
    batch.set(("next", "image"), batch["next", "image"].float())
    return batch


def large_margin(
    values: torch.Tensor, expert: torch.Tensor, margin: float, allowed: torch.Tensor | None = None
) -> torch.Tensor:
    """DQfD's large-margin loss, mean over the batch: max_a [Q(s, a) + m 1(a != a_E)] - Q(s, a_E) for values (B, A)
    and expert actions (B,); ``allowed`` (B, A) limits the max to those actions (the feasible ones)."""
    expert = expert[:, None]
    raised = values + torch.full_like(values, margin).scatter(1, expert, 0.0)
    if allowed is not None:
        raised = raised.masked_fill(~allowed, -torch.inf)
    return (raised.max(1).values - values.gather(1, expert)[:, 0]).mean()


def margin_loss(network: torch.nn.Module, batch: TensorDictBase, margin: float) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`large_margin` towards the batch's ``expert`` and the share of greedy actions equal to it."""
    values = network(batch["image"], batch["scalars"])
    agreement = (values.detach().argmax(1) == batch["expert"]).float().mean()
    return large_margin(values, batch["expert"], margin), agreement


def pretrain(dqn_algorithm: object, data: Demonstrations, dqn: DqnConfig) -> pd.DataFrame:
    """``dqn.pretrain_updates`` updates of ``dqn_algorithm``'s loss (TorchRL ``DQNLoss``) plus the margin on the
    demonstrations; the online network ends with the weights of the logged update of the lowest held-out TD loss
    (and the target network with them), logged ``PRETRAIN_LOGS`` times. Returns the logged history (``selected``
    marks that update)."""
    loss, optimizer, updater = dqn_algorithm.loss, dqn_algorithm.optimizer, dqn_algorithm.updater
    network = dqn_algorithm.modules["network"]
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(len(data.train)), batch_size=dqn.batch_size)
    buffer.extend(data.train)
    history = FitLog("updates", prefix="pretrain ")
    log_every = max(1, math.ceil(dqn.pretrain_updates / PRETRAIN_LOGS))
    for update in range(dqn.pretrain_updates):
        batch = as_float(buffer.sample())
        td = loss(batch)["loss"]
        margin, agreement = margin_loss(network, batch, dqn.margin)
        total = td + dqn.margin_weight * margin
        optimizer.zero_grad()
        total.backward()
        optimizer.step()
        updater.step()
        history.record(
            {"loss_td": float(td.detach()), "loss_margin": float(margin.detach()), "agreement": float(agreement)}
        )
        done = update + 1
        if done % log_every == 0 or done == dqn.pretrain_updates:
            history.log(
                done,
                held_out_metrics(loss, network, data, dqn.margin),
                score=lambda row: row.get("valid_loss_td", row["train_loss_td"]),
                weights=lambda: {k: v.detach().clone() for k, v in network.state_dict().items()},
            )
    if history.best_weights is not None:
        network.load_state_dict(history.best_weights)
        with torch.no_grad():  # the target network starts from the kept weights too
            loss.target_value_network_params.update_(loss.value_network_params.data)
    return history.frame()


@torch.no_grad()
def held_out_metrics(
    loss: object, network: torch.nn.Module, data: Demonstrations, margin: float, batch: int = 512
) -> dict[str, float]:
    """TD loss, margin loss and agreement with the heuristic over all held-out transitions."""
    if data.held_out is None:
        return {}
    totals = {"loss_td": 0.0, "loss_margin": 0.0, "agreement": 0.0}
    for start in range(0, len(data.held_out), batch):
        part = as_float(data.held_out[start : start + batch].clone())
        value, agree = margin_loss(network, part, margin)
        for key, amount in (("loss_td", loss(part)["loss"]), ("loss_margin", value), ("agreement", agree)):
            totals[key] += float(amount) * len(part)
    return {key: value / len(data.held_out) for key, value in totals.items()}

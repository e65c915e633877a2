"""``mssearch train asp``: DQN (paper §V-B, §VI-C) with TorchRL on the action-selection sub-POMDP.

TorchRL's ``DQNLoss`` (double DQN, a delayed target network updated softly), a ``QValueActor`` with an
``EGreedyModule`` (epsilon annealed over ``dqn.eps_steps`` environment steps after ``dqn.init_random_steps``
uniform ones), plugged into the loop both trainers share (``mssearch/rl/common/loop.py``): ``dqn.updates_per_step``
updates per collected step. The budget is ``dqn.episodes`` episodes. With ``dqn.symmetry`` every replay sample is
mirrored about a random centre line of the bin (``MirrorAugmentation``, not in the paper).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import OneHot
from torchrl.envs import EnvBase, GymWrapper
from torchrl.modules import EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, SoftUpdate

from mssearch.config import DqnConfig
from mssearch.io import atomic_write_text
from mssearch.policies.hierarchy import ACTIONS, HeuristicAsp
from mssearch.policies.learned.checkpoints import ASP_KIND
from mssearch.policies.learned.networks import QNetwork
from mssearch.policies.learned.observations import SCALAR_IS_TARGET, SCALAR_Q_GRASP
from mssearch.policies.setups import heuristic_asp
from mssearch.rl.asp.demonstrations import Demonstrations, pretrain
from mssearch.rl.asp.env import make_asp_env
from mssearch.rl.common.curves import plot_learning_curve
from mssearch.rl.common.files import load_checkpoint, load_replay, loss_state, save_atomic, save_checkpoint
from mssearch.rl.common.loop import (
    CHECKPOINT,
    Run,
    Schedule,
    make_collector,
    make_environment,
    make_logger,
    make_replay_buffer,
    resumed_baselines,
    start_run,
    train_loop,
)
from mssearch.rl.common.symmetry import MirrorAugmentation
from mssearch.seeds import Split, split_seeds
from mssearch.spec import Experiment

log = logging.getLogger(__name__)
EXPORT = "asp_policy.pt"


def make_env(spec: Experiment, seed: int | None = None) -> EnvBase:
    """The ASP env of an experiment (in a worker process) for TorchRL."""
    return make_environment(GymWrapper(make_asp_env(spec)), seed)


def make_modules(action_spec: Any, dqn: DqnConfig) -> dict[str, Any]:
    """Q-network, greedy Q actor, epsilon-greedy exploration and the collection policy."""
    network = QNetwork()
    actor = QValueActor(
        TensorDictModule(network, in_keys=["image", "scalars"], out_keys=["action_value"]),
        in_keys=["image", "scalars"],
        spec=action_spec,
    )
    greedy = EGreedyModule(action_spec, eps_init=dqn.eps_init, eps_end=dqn.eps_end, annealing_num_steps=dqn.eps_steps)
    return {"network": network, "actor": actor, "greedy": greedy, "policy": TensorDictSequential(actor, greedy)}


def make_loss(modules: dict, dqn: DqnConfig) -> DQNLoss:
    """Double DQN with a delayed target network, ``dqn.gamma``."""
    loss = DQNLoss(modules["actor"], delay_value=True, double_dqn=True, loss_function="l2")
    loss.make_value_estimator(gamma=dqn.gamma)
    return loss


class Dqn:
    """DQN in the shared loop (:class:`~mssearch.rl.common.loop.Algorithm`): modules, loss, optimizer, target updates,
    epsilon, checkpoints and exports, and the periodic evaluation of the greedy policy against the heuristic ASP on
    the validation heaps."""

    def __init__(self, spec: Experiment, run: Run) -> None:
        self.spec, self.run = spec, run
        settings = spec.dqn
        self.modules = make_modules(OneHot(3), settings)
        self.loss = make_loss(self.modules, settings)
        self.loss.to(run.device)
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=settings.lr)
        self.updater = SoftUpdate(self.loss, tau=settings.tau)
        self.buffer = make_replay_buffer(
            settings.buffer_size, settings.batch_size, MirrorAugmentation() if settings.symmetry else None
        )
        self.eval_env = make_asp_env(spec)
        self.reference: dict[str, float] = {}

    def resume(self, path: str, state: dict) -> None:
        checkpoint = load_checkpoint(path)
        state.update(checkpoint["counters"])
        self.modules["network"].load_state_dict(checkpoint["network"])
        self.loss.load_state_dict(checkpoint["loss"], strict=False)
        self.optimizer.load_state_dict(checkpoint["optimizer"])
        self.modules["greedy"].eps.copy_(torch.as_tensor(checkpoint["epsilon"]))
        load_replay(self.buffer, path, checkpoint.get("replay"))

    def store(self, batch: TensorDictBase) -> TensorDictBase:
        return batch

    def collected(self, steps: int) -> dict[str, float]:
        self.modules["greedy"].step(steps)
        return {"epsilon": float(self.modules["greedy"].eps)}

    def update(self, sample: TensorDictBase) -> dict[str, float]:
        value = self.loss(sample)["loss"]
        self.optimizer.zero_grad()
        value.backward()
        self.optimizer.step()
        self.updater.step()
        return {"loss": float(value.detach())}

    def save(self, state: dict) -> None:
        state["baselines"] = self.reference
        _checkpoint(self.run.folder, self.modules, self.loss, self.optimizer, self.buffer, state, self.run.config)
        plot_learning_curve(
            self.run.folder, experiment="asp", metric="episode_return", window=20, ylabel="episode return"
        )

    def evaluate(self, state: dict) -> dict[str, float]:
        """Greedy policy vs the heuristic ASP (once per run) on the validation heaps."""
        heaps = self.run.train.eval_episodes
        scores = evaluate_asp(self.eval_env, greedy_choice(self.modules["network"]), heaps)
        if not self.reference:
            heuristic = evaluate_asp(self.eval_env, heuristic_choice(heuristic_asp(self.spec.setup.heuristic)), heaps)
            self.reference.update({f"heuristic_{key}": value for key, value in heuristic.items()})
        return {**{f"policy_{key}": value for key, value in scores.items()}, **self.reference}

    def close(self) -> None:
        self.eval_env.close()


def train_asp(spec: Experiment) -> Path:
    """Run (or resume) DQN training; checkpoints, metrics and the exported Q-network go into the run dir. With
    ``dqn.demonstrations``, a fresh run first pretrains on them (``pretrain_metrics.csv``; a run resumed from a
    checkpoint has done so already); with ``dqn.episodes`` 0 that is all, and its weights are the export."""
    run = start_run(spec)
    dqn = Dqn(spec, run)
    settings, env = spec.dqn, spec.asp_env
    state: dict[str, Any] = {"frames": 0, "updates": 0, "episodes": 0}
    if run.train.resume:
        dqn.resume(run.train.resume, state)
    if settings.demonstrations and not run.train.resume:
        data = Demonstrations(settings.demonstrations, settings, heuristic_asp(spec.setup.heuristic), env.max_steps)
        log.info("pretraining on %d demonstration transitions of %d episodes", len(data.train), data.episodes)
        history = pretrain(dqn, data, settings)
        atomic_write_text(run.folder / "pretrain_metrics.csv", history.to_csv(index=False))
        state["pretrained"] = {"episodes": data.episodes, "transitions": len(data.train)}
        if settings.episodes == 0:
            try:
                _export(run.folder, dqn.modules, state, run.config)
            finally:
                dqn.close()
            log.info("trained offline only (dqn.episodes=0): %s in %s", EXPORT, run.folder)
            return run.folder
    dqn.reference = resumed_baselines(state, baseline_conditions(spec))
    total = settings.episodes * env.max_steps  # at most; episodes end early on the rollout's stops
    collector = make_collector(run, make_env, dqn.modules["policy"], state["frames"], total, settings.init_random_steps)
    schedule = Schedule(
        total=total,
        init_random_steps=settings.init_random_steps,
        updates_per_step=settings.updates_per_step,
        batch_size=settings.batch_size,
        checkpoint_every=settings.checkpoint_every,
        eval_every=settings.eval_every,
        episodes=settings.episodes,
        evaluate_at_end=True,
    )
    try:
        train_loop(run, collector, dqn.buffer, make_logger(run, "asp"), dqn, state, schedule, "train asp")
    finally:
        dqn.close()
    return run.folder


def baseline_conditions(spec: Experiment) -> dict:
    """What the baselines' periodic scores depend on: the evaluation heaps (heap size, how many, the setup's
    qualities)."""
    return {"heap": spec.asp_env.heap, "heaps": spec.train.eval_episodes, "setup": spec.setup.id}


def evaluate_asp(env: Any, choose: Callable[[Any, dict], int], episodes: int) -> dict[str, float]:
    """Success rate and mean return of ``choose(env, observation) -> action index`` on fixed evaluation heaps
    (the first ``episodes`` heaps of the ``validation`` split, disjoint from training and test heaps), and
    ``target_grasp_rate``: of the choices for the perceived target while its grasp was feasible (is_target 1,
    q_grasp >= 0), the share that grasped (the heuristic ASP at grasp threshold 0: 1.0; 0 when no such choice came
    up). A learned ASP that pushes or skips a graspable target throws away the one action that can end the
    episode."""
    successes, total, feasible, grasped = 0, 0.0, 0, 0
    for episode, scene_seed in enumerate(split_seeds(Split.validation, episodes)):
        observation, _ = env.reset(seed=episode, options={"scene_seed": scene_seed})
        done, info = False, {}
        while not done:
            action = choose(env, observation)
            scalars = observation["scalars"]
            if scalars[SCALAR_IS_TARGET] > 0.5 and scalars[SCALAR_Q_GRASP] >= 0.0:
                feasible += 1
                grasped += ACTIONS[action] == "grasp"
            observation, reward, terminated, truncated, info = env.step(action)
            total += reward
            done = terminated or truncated
        successes += info.get("stop") == "success"
    return {
        "success_rate": successes / max(1, episodes),
        "return": total / max(1, episodes),
        "target_grasp_rate": grasped / feasible if feasible else 0.0,
    }


def greedy_choice(network: torch.nn.Module) -> Callable[[Any, dict], int]:
    def choose(_: Any, observation: dict) -> int:
        with torch.no_grad():
            device = next(network.parameters()).device
            values = network(
                torch.from_numpy(observation["image"])[None].to(device),
                torch.from_numpy(observation["scalars"])[None].to(device),
            )
        return int(torch.argmax(values))

    return choose


def heuristic_choice(asp: HeuristicAsp) -> Callable[[Any, dict], int]:
    """``choose(env, observation) -> action index``: the heuristic ASP's choice from an observation's scalars
    (q_grasp and q_push at 2 and 3)."""
    return lambda env, observation: ACTIONS.index(
        asp.select(None, 0, float(observation["scalars"][2]), float(observation["scalars"][3]))
    )


def _checkpoint(folder: Path, modules: dict, loss: Any, optimizer: Any, buffer: Any, state: dict, config: dict) -> None:
    save_checkpoint(
        folder / CHECKPOINT,
        "mssearch-asp-checkpoint",
        buffer,
        state,
        config,
        network=modules["network"].state_dict(),
        loss=loss_state(loss),
        optimizer=optimizer.state_dict(),
        epsilon=float(modules["greedy"].eps),
    )
    # The inference weights too, at every checkpoint: an interrupted run still has a policy to evaluate.
    _export(folder, modules, state, config)


def _export(folder: Path, modules: dict, state: dict, config: dict) -> None:
    """The inference weights (``asp_policy.pt``) with the counters that made them."""
    meta = {key: state[key] for key in ("frames", "updates", "episodes")}
    if "pretrained" in state:
        meta["pretrained"] = state["pretrained"]
    save_atomic(
        {"kind": ASP_KIND, "network": modules["network"].state_dict(), "meta": {**meta, "config": config}},
        folder / EXPORT,
    )

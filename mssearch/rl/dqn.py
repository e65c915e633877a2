"""``mssearch train asp``: DQN (paper §V-B, §VI-C) with TorchRL on the action-selection sub-POMDP.

TorchRL's ``DQNLoss`` (double DQN, a delayed target network updated softly), a ``QValueActor`` with an
``EGreedyModule`` (epsilon annealed over ``train.eps_steps`` environment steps), a replay buffer and a collector
over ``train.workers`` simulation processes; ``train.updates_per_step`` updates per collected step.

Warm-up (``train.asp_warmup``): the first ``train.init_random_steps`` steps fill the replay buffer before the first
update, with uniform random actions (``random``, the default) or with the heuristic ASP's choices explored
epsilon-greedily at ``train.eps_init`` (``heuristic``; the epsilon schedule starts after it). Not in the paper: on
heaps of 20 random choices rarely retrieve the target, so the first replay holds almost no +20 to learn from,
where the heuristic ASP retrieves over 40% of the targets with the learned push (docs/history.md); DQN is off-policy,
so its targets stay those of the greedy policy.

Mirrors (``train.symmetry``, off by default, not in the paper): every replay sample mirrored about a random centre
line of the bin (``MirrorAugmentation`` in ``mssearch/rl/symmetry.py``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict.nn import TensorDictModuleBase
from tqdm import tqdm

from mssearch.rl.curves import plot_learning_curve
from mssearch.rl.files import load_replay, loss_state, prune_replays, save_atomic, save_replay
from mssearch.rl.networks import QNetwork
from mssearch.rl.sac import load_checkpoint
from mssearch.rl.setup import Interruption, make_collection, resumed_baselines, shutdown, start_run
from mssearch.rl.symmetry import MirrorAugmentation

CHECKPOINT = "checkpoint.pt"
EXPORT = "asp_policy.pt"
POLICY_KIND = "mssearch-asp-policy"


def make_env(config: dict, seed: int | None = None) -> Any:
    from torchrl.envs import GymWrapper

    from mssearch.rl.asp_env import ActionSelectionEnv

    env = GymWrapper(ActionSelectionEnv(config))
    if seed is not None:
        env.set_seed(seed)
    return env


class HeuristicWarmup(TensorDictModuleBase):
    """While ``active``, replaces the Q actor's ``action`` by the heuristic ASP's choice for the observation's
    (q_grasp, q_push) (its scalars 2 and 3), one-hot. Written by hand: a rule over two observation entries, which no
    TorchRL module expresses; the rule itself is ``HeuristicAsp.select``."""

    in_keys = ["scalars", "action"]
    out_keys = ["action"]

    def __init__(self, grasp_threshold: float, push_threshold: float) -> None:
        super().__init__()
        self.choose = heuristic_index(grasp_threshold, push_threshold)
        self.active = False

    def forward(self, tensordict: Any) -> Any:
        if not self.active:
            return tensordict
        action, scalars = tensordict.get("action"), tensordict.get("scalars")
        chosen = torch.zeros_like(action).reshape(-1, action.shape[-1])
        for row, values in enumerate(scalars.reshape(-1, scalars.shape[-1]).tolist()):
            chosen[row, self.choose(values)] = 1
        tensordict.set("action", chosen.reshape(action.shape))
        return tensordict


def make_modules(action_spec: Any, train: Any, asp: Any = None) -> dict[str, Any]:
    """Q-network, greedy Q actor, the warm-up's heuristic (thresholds of ``asp``, the root config's ``asp``
    section; the heuristic ASP's defaults without it), epsilon-greedy exploration and the collection policy."""
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torchrl.modules import EGreedyModule, QValueActor

    network = QNetwork()
    actor = QValueActor(
        TensorDictModule(network, in_keys=["image", "scalars"], out_keys=["action_value"]),
        in_keys=["image", "scalars"],
        spec=action_spec,
    )
    greedy = EGreedyModule(
        action_spec, eps_init=train.eps_init, eps_end=train.eps_end, annealing_num_steps=train.eps_steps
    )
    from mssearch.config import AspConfig

    thresholds = asp if asp is not None else AspConfig()
    warmup = HeuristicWarmup(thresholds.grasp_threshold, thresholds.push_threshold)
    return {
        "network": network,
        "actor": actor,
        "warmup": warmup,
        "greedy": greedy,
        "policy": TensorDictSequential(actor, warmup, greedy),
    }


def make_loss(modules: dict, train: Any) -> Any:
    from torchrl.objectives import DQNLoss

    loss = DQNLoss(modules["actor"], delay_value=True, double_dqn=True, loss_function="l2")
    loss.make_value_estimator(gamma=train.gamma)
    return loss


def train_asp(cfg: Any) -> Path:
    """Run (or resume) DQN training; checkpoints, metrics and the exported Q-network go into the run dir."""
    from torchrl.data import OneHot
    from torchrl.objectives import SoftUpdate

    run = start_run(cfg)
    folder, train, device, config, threads, workers = (
        run.folder,
        run.train,
        run.device,
        run.config,
        run.threads,
        run.workers,
    )
    state: dict[str, Any] = {"frames": 0, "updates": 0, "episodes": 0}
    checkpoint = load_checkpoint(train.resume) if train.resume else None
    if checkpoint is not None:
        state.update(checkpoint["counters"])
    modules = make_modules(OneHot(3), train, cfg.asp)
    heuristic_warmup = train.asp_warmup == "heuristic"

    def warming_up() -> bool:
        return heuristic_warmup and state["frames"] < train.init_random_steps

    modules["warmup"].active = warming_up()
    loss = make_loss(modules, train)
    loss.to(device)
    optimizer = torch.optim.Adam(loss.parameters(), lr=train.lr)
    updater = SoftUpdate(loss, tau=train.tau)
    if checkpoint is not None:
        modules["network"].load_state_dict(checkpoint["network"])
        loss.load_state_dict(checkpoint["loss"], strict=False)
        optimizer.load_state_dict(checkpoint["optimizer"])
        modules["greedy"].eps.copy_(torch.as_tensor(checkpoint["epsilon"]))
    from mssearch.rl.asp_env import ActionSelectionEnv, episode_step_limit

    total = train.episodes * episode_step_limit(train, cfg.heap)  # at most; episodes end early on the rollout's stops
    remaining = max(0, total - state["frames"]) if state["episodes"] < train.episodes else 0
    collector, buffer, logger = make_collection(
        run, make_env, modules["policy"], state["frames"], total, "asp", random_warmup=not heuristic_warmup
    )
    if train.symmetry:
        buffer.append_transform(MirrorAugmentation())
    if checkpoint is not None:
        load_replay(buffer, train.resume, checkpoint.get("replay"))
    progress = tqdm(total=total, initial=state["frames"], unit="step", desc="train asp", disable=not train.progress)
    returns: list[float] = []
    episode_return = np.zeros(workers)
    eval_env = ActionSelectionEnv(config)
    reference: dict[str, float] = resumed_baselines(state, baseline_conditions(cfg))
    next_eval = state["frames"] + train.eval_every
    evaluated = [state["frames"]]

    def evaluate_now() -> None:
        """Greedy policy vs the heuristic ASP (once per run) on the fixed evaluation heaps, logged."""
        scores = evaluate_asp(eval_env, greedy_choice(modules["network"]), train.eval_episodes)
        if not reference:
            heuristic = evaluate_asp(eval_env, heuristic_choice(cfg), train.eval_episodes)
            reference.update({f"heuristic_{key}": value for key, value in heuristic.items()})
        for name, value in {**{f"policy_{k}": v for k, v in scores.items()}, **reference}.items():
            logger.log_scalar(f"eval_{name}", value, step=state["frames"])
        evaluated[0] = state["frames"]

    next_checkpoint = state["frames"] + train.checkpoint_every
    start_frames = state["frames"]
    interruption = Interruption()  # from here SIGTERM or Ctrl-C ends the loop after its batch
    try:
        for batch in collector if remaining else []:
            if state["frames"] == start_frames:
                torch.set_num_threads(threads)  # the workers have started now
            batch = batch.reshape(-1)
            buffer.extend(batch.cpu())
            state["frames"] += batch.numel()
            if not modules["warmup"].active:  # a heuristic warm-up explores at eps_init; the schedule starts after
                modules["greedy"].step(batch.numel())
            modules["warmup"].active = warming_up()
            rewards = batch.get(("next", "reward")).flatten().numpy()
            dones = batch.get(("next", "done")).flatten().numpy()
            for index, (reward, done) in enumerate(zip(rewards, dones)):
                episode_return[index % workers] += reward
                if done:
                    returns.append(float(episode_return[index % workers]))
                    logger.log_scalar("episode_return", returns[-1], step=state["frames"])
                    episode_return[index % workers] = 0.0
                    state["episodes"] += 1
            if state["frames"] >= train.init_random_steps and len(buffer) >= train.batch_size:
                for _ in range(train.updates_per_step * batch.numel()):
                    sample = buffer.sample().to(device)
                    value = loss(sample)["loss"]
                    optimizer.zero_grad()
                    value.backward()
                    optimizer.step()
                    updater.step()
                    state["updates"] += 1
                collector.update_policy_weights_()
                logger.log_scalar("loss", float(value.detach()), step=state["frames"])
            logger.log_scalar("epsilon", float(modules["greedy"].eps), step=state["frames"])
            progress.update(batch.numel())
            progress.set_postfix(
                episodes=state["episodes"],
                ret=f"{np.mean(returns[-20:]):+.1f}" if returns else "-",
                eps=f"{float(modules['greedy'].eps):.2f}",
            )
            if state["frames"] >= next_checkpoint:
                _checkpoint(folder, modules, loss, optimizer, buffer, state, config)
                next_checkpoint += train.checkpoint_every
            if state["frames"] >= next_eval:
                evaluate_now()
                next_eval += train.eval_every
            if state["episodes"] >= train.episodes or interruption.happened:  # the budget is episodes, not frames
                break
        if state["frames"] > evaluated[0] and not interruption.happened:  # the final policy is always evaluated
            evaluate_now()
    except Exception:
        if not interruption.happened:  # after Ctrl-C a worker may fail first (it gets the signal too)
            raise
    finally:
        interruption.restore()
        progress.close()
        shutdown(collector, interruption.happened)
        eval_env.close()
    state["baselines"] = reference
    _checkpoint(folder, modules, loss, optimizer, buffer, state, config)
    plot_learning_curve(folder, experiment="asp", metric="episode_return", window=20, ylabel="episode return")
    interruption.report(folder, state["frames"], CHECKPOINT)
    print(f"trained {state['frames']} steps, {state['updates']} updates; checkpoint and {EXPORT} in {folder}")
    return folder


def baseline_conditions(cfg: Any) -> dict:
    """What the baselines' periodic scores depend on: the evaluation heaps (heap size, how many, the setup's
    qualities) and, when it is not the paper's -1, the skip reward (the returns' units). Checkpoints written before
    the skip reward existed hold the first three only, which their runs match."""
    conditions = {"heap": cfg.heap, "heaps": cfg.train.eval_episodes, "setup": cfg.setup.id}
    if cfg.train.asp_skip_reward != -1.0:
        conditions["skip_reward"] = cfg.train.asp_skip_reward
    return conditions


def evaluate_asp(env: Any, choose: Any, episodes: int) -> dict[str, float]:
    """Success rate and mean return of ``choose(env, observation) -> action index`` on fixed evaluation heaps
    (the first ``episodes`` heaps of the ``validation`` split, disjoint from training and test heaps), and
    ``target_grasp_rate``: of the choices for the perceived target while its grasp was feasible (is_target 1,
    q_grasp >= 0), the share that grasped (the heuristic ASP at grasp threshold 0: 1.0; 0 when no such choice came
    up). A learned ASP that pushes or skips
    a graspable target throws away the one action that can end the episode (docs/history.md)."""
    from mssearch.policies.hierarchy import ACTIONS
    from mssearch.rl.asp_env import SCALAR_IS_TARGET, SCALAR_Q_GRASP
    from mssearch.seeds import Split, split_seeds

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


def greedy_choice(network: Any) -> Any:
    def choose(_: Any, observation: dict) -> int:
        with torch.no_grad():
            device = next(network.parameters()).device
            values = network(
                torch.from_numpy(observation["image"])[None].to(device),
                torch.from_numpy(observation["scalars"])[None].to(device),
            )
        return int(torch.argmax(values))

    return choose


def heuristic_index(grasp_threshold: float, push_threshold: float) -> Any:
    """``choose(scalars) -> action index``: the heuristic ASP's choice for an observation's scalars (q_grasp and
    q_push at 2 and 3)."""
    from mssearch.policies.hierarchy import ACTIONS, HeuristicAsp

    asp = HeuristicAsp(grasp_threshold, push_threshold)
    return lambda scalars: ACTIONS.index(asp.select(None, 0, float(scalars[2]), float(scalars[3])))


def heuristic_choice(cfg: Any) -> Any:
    choose = heuristic_index(cfg.asp.grasp_threshold, cfg.asp.push_threshold)
    return lambda env, observation: choose(observation["scalars"])


def _checkpoint(folder: Path, modules: dict, loss: Any, optimizer: Any, buffer: Any, state: dict, config: dict) -> None:
    """The replay buffer first, then the checkpoint that names it, then the older replays go (as for the push
    policy)."""
    replay = save_replay(buffer, folder, state["frames"])
    save_atomic(
        {
            "kind": "mssearch-asp-checkpoint",
            "replay": replay,
            "network": modules["network"].state_dict(),
            "loss": loss_state(loss),
            "optimizer": optimizer.state_dict(),
            "epsilon": float(modules["greedy"].eps),
            "counters": dict(state),
            "config": config,
        },
        folder / CHECKPOINT,
    )
    prune_replays(folder, replay)
    # The inference weights too, at every checkpoint: an interrupted run still has a policy to evaluate.
    save_atomic(
        {
            "kind": POLICY_KIND,
            "network": modules["network"].state_dict(),
            "meta": {
                "frames": state["frames"],
                "updates": state["updates"],
                "episodes": state["episodes"],
                "config": config,
            },
        },
        folder / EXPORT,
    )

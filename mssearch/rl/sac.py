"""``mssearch train push``: SAC (paper §IV-B, §VI-C) with TorchRL on the push sub-POMDP.

Factories build the env, the shared encoder, actor, twin critics, loss, collector and replay buffer; the loop
collects one push per environment worker, stores it, and runs ``train.updates_per_step`` SAC updates per
collected step.

Encoder sharing (``shared/notes/torchrl-0.14.md``): SACLoss silently copies an encoder that is part of both the
actor and the critics. Here the encoder is *outside* the loss: each update encodes the batch once (``feature``
and ``("next", "feature")``), the critics and the actor read the feature, and :class:`FeatureSACLoss` detaches
it in the actor loss, so the one encoder is trained by the critic loss (as in SAC-AE / DrQ) and is the very
module the collector's policy uses. This is also the fast path (one encoder pass per batch, not one per head).

The TD target's features, ``("next", "feature")``, come from a *target encoder*, a copy of the encoder soft-updated
with the critics' target heads (``train.tau``), so that the target critics see the features of the encoder they
lag behind, as in SAC-AE. With the online encoder there instead, the lagging target heads met features that had
moved on, and the critics diverged: on a run of 3,000 steps their Q values reached 1-24 cm where returns are about
-1 to 1, with no difference between pushes into a wall and free ones (docs/push_training/README.md).
"""

from __future__ import annotations

import copy
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from tqdm import tqdm

from mssearch.rl.curves import plot_learning_curve
from mssearch.rl.files import load_file, load_replay, loss_state, prune_replays, save_atomic, save_replay
from mssearch.rl.networks import ActorHead, CriticHead, Encoder
from mssearch.rl.setup import Interruption, make_collection, resumed_baselines, shutdown, start_run
from mssearch.rl.symmetry import D4Augmentation

CHECKPOINT = "checkpoint.pt"
EXECUTED = "executed_action"  # the info key of push_env.WallProjection, read into ("next", EXECUTED)
GRAD_CLIP = 10.0  # gradient-norm clip of each update: keeps one bad batch from blowing up the critics
EXPORT = "push_policy.pt"


def _feature_sac_loss() -> type:
    """The SACLoss subclass, built on first use so that importing this module does not import torchrl."""
    from torchrl.objectives import SACLoss

    class _FeatureSACLoss(SACLoss):
        """SACLoss whose actor loss sees a detached ``feature``: only the critic loss trains the encoder."""

        def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
            detached = tensordict.clone(False)
            detached.set("feature", tensordict.get("feature").detach())
            return super().actor_loss(detached)

    return _FeatureSACLoss


def make_env(config: dict, seed: int | None = None) -> Any:
    """The push env wrapped for TorchRL (one PyBullet client per env, made in the process that steps it); with
    ``train.wall_projection`` inside :class:`~mssearch.rl.push_env.WallProjection`, whose executed action the
    wrapper reads into ``("next", "executed_action")``."""
    from torchrl.data import Unbounded
    from torchrl.envs import GymWrapper
    from torchrl.envs.libs.gym import default_info_dict_reader

    from mssearch.rl.push_env import PushEnv, WallProjection

    projected = bool(config.get("train", {}).get("wall_projection", False))
    env = GymWrapper(WallProjection(PushEnv(config)) if projected else PushEnv(config))
    if projected:
        spec = Unbounded(shape=(6,), dtype=torch.float32)
        env.set_info_dict_reader(default_info_dict_reader([EXECUTED], spec=[spec]))
    if seed is not None:
        env.set_seed(seed)
    return env


def make_modules(action_spec: Any) -> dict[str, Any]:
    """Encoder, its target copy, actor (reads ``feature``), critic (reads ``feature`` and ``action``), collection
    policy."""
    from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator

    encoder = TensorDictModule(Encoder(1), in_keys=["observation"], out_keys=["feature"])
    actor = ProbabilisticActor(
        TensorDictModule(ActorHead(), in_keys=["feature"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
    )
    critic = ValueOperator(CriticHead(), in_keys=["feature", "action"])
    policy = TensorDictSequential(encoder, actor)
    target_encoder = copy.deepcopy(encoder.module).requires_grad_(False)
    return {"encoder": encoder, "target_encoder": target_encoder, "actor": actor, "critic": critic, "policy": policy}


def make_loss(modules: dict[str, Any], cfg: Any) -> Any:
    loss = _feature_sac_loss()(
        actor_network=modules["actor"],
        qvalue_network=modules["critic"],
        num_qvalue_nets=2,
        loss_function="l2",
        delay_qvalue=True,
        alpha_init=cfg.train.alpha_init,
    )
    loss.make_value_estimator(gamma=cfg.train.gamma)
    return loss


def random_transitions(size: int) -> TensorDictBase:
    """``size`` synthetic push transitions (random observations, actions and rewards, none terminal): what a
    benchmark or test of the update needs, without an env."""
    from tensordict import TensorDict

    return TensorDict(
        {
            "observation": torch.rand(size, 1, 40, 40),
            "action": torch.rand(size, 6) * 2 - 1,
            ("next", "observation"): torch.rand(size, 1, 40, 40),
            ("next", "reward"): torch.randn(size, 1),
            ("next", "done"): torch.zeros(size, 1, dtype=torch.bool),
            ("next", "terminated"): torch.zeros(size, 1, dtype=torch.bool),
        },
        batch_size=[size],
    )


def encode_batch(modules: dict[str, Any], batch: TensorDictBase) -> TensorDictBase:
    """Add ``feature`` (the encoder's, with gradient) and ``("next", "feature")`` (the target encoder's) to a
    sampled batch."""
    batch.set("feature", modules["encoder"].module(batch.get("observation")))
    with torch.no_grad():
        batch.set(("next", "feature"), modules["target_encoder"](batch.get(("next", "observation"))))
    return batch


@torch.no_grad()
def soft_update(target: torch.nn.Module, source: torch.nn.Module, tau: float) -> None:
    """target <- (1 - tau) target + tau source. By hand: TorchRL's SoftUpdate updates only a loss module's own
    target parameters, and the encoder lives outside the loss (see the module docstring)."""
    torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)


def load_checkpoint(path: str | Path) -> dict:
    """A training checkpoint to resume from (one-line ConfigError when missing or corrupt)."""
    return load_file(path, "train.resume", None, "a checkpoint.pt written by 'mssearch train'")


def export_policy(modules: dict[str, Any], loss: Any, path: Path, meta: dict) -> None:
    """Inference weights only: encoder, actor head and the first critic head, the observation they were trained
    on (``push_env.OBSERVATION``), plus metadata."""
    from mssearch.rl.push_env import OBSERVATION

    # The loss holds the critics' parameters stacked (one row per critic), keyed like "module.net.0.weight".
    critic_state = {
        "net." + key.split("net.", 1)[1]: value.detach().clone()
        for key, value in loss.qvalue_network_params[0].flatten_keys(".").items()
    }
    save_atomic(
        {
            "kind": "mssearch-push-policy",
            "observation": OBSERVATION,
            "encoder": modules["encoder"].module.state_dict(),
            "actor": modules["actor"].module[0].module.state_dict(),
            "critic": critic_state,
            "meta": meta,
        },
        path,
    )


def train_push(cfg: Any) -> Path:
    """Run (or resume) SAC training; checkpoints, metrics and the exported policy go into the run dir."""
    from torchrl.data import Bounded
    from torchrl.objectives import SoftUpdate

    from mssearch.policies.learned_push import FALLBACK_SAMPLES, LearnedPushPolicy
    from mssearch.rl.push_env import PushEnv
    from mssearch.rl.push_eval import baselines, plugin_reward_per_push, policy_reward_per_push

    run = start_run(cfg)
    folder, train, device, config, threads = run.folder, run.train, run.device, run.config, run.threads
    modules = make_modules(Bounded(low=-1.0, high=1.0, shape=(6,)))
    loss = make_loss(modules, cfg)
    for module in (modules["encoder"], modules["target_encoder"], loss):
        module.to(device)
    parameters = list(modules["encoder"].parameters()) + list(loss.parameters())
    optimizer = torch.optim.Adam(parameters, lr=train.lr)
    updater = SoftUpdate(loss, tau=train.tau)
    state = {"frames": 0, "updates": 0, "episodes": 0}
    if train.resume:
        checkpoint = load_checkpoint(train.resume)
        modules["encoder"].module.load_state_dict(checkpoint["encoder"])
        # Checkpoints from before the target encoder existed resume with a fresh copy of the encoder.
        modules["target_encoder"].load_state_dict(checkpoint.get("target_encoder", checkpoint["encoder"]))
        loss.load_state_dict(checkpoint["loss"], strict=False)
        optimizer.load_state_dict(checkpoint["optimizer"])
        state.update(checkpoint["counters"])
    total = train.episodes * cfg.push_env.pushes
    remaining = max(0, total - state["frames"])
    collector, buffer, logger = make_collection(run, make_env, modules["policy"], state["frames"], total, "push")
    if train.symmetry:
        buffer.append_transform(D4Augmentation())
    if train.resume:
        load_replay(buffer, train.resume, checkpoint.get("replay"))
    progress = tqdm(total=total, initial=state["frames"], unit="step", desc="train push", disable=not train.progress)
    rewards: list[float] = []
    eval_env = PushEnv(config)
    conditions = {"heap": cfg.push_env.heap, "pushes": cfg.push_env.pushes, "heaps": train.eval_episodes}
    reference: dict[str, float] = resumed_baselines(state, conditions)
    next_checkpoint = state["frames"] + train.checkpoint_every
    next_eval = state["frames"] + train.eval_every
    clock, start_frames = time.perf_counter(), state["frames"]
    interruption = Interruption()  # from here SIGTERM or Ctrl-C ends the loop after its batch
    try:
        for batch in collector if remaining else []:
            if state["frames"] == start_frames:
                torch.set_num_threads(threads)  # the workers have started now
            batch = store_executed(batch.reshape(-1))
            buffer.extend(batch.cpu())
            state["frames"] += batch.numel()
            rewards.extend(batch.get(("next", "reward")).flatten().tolist())
            state["episodes"] += int(batch.get(("next", "done")).sum())
            if state["frames"] >= train.init_random_steps and len(buffer) >= train.batch_size:
                for _ in range(train.updates_per_step * batch.numel()):
                    metrics = update(buffer, modules, loss, optimizer, updater, device, train.tau)
                    state["updates"] += 1
                collector.update_policy_weights_()
                for name, value in metrics.items():
                    logger.log_scalar(name, value, step=state["frames"])
            mean_reward = float(np.mean(rewards[-50:])) if rewards else 0.0
            logger.log_scalar(
                "reward_per_push", float(np.mean(batch.get(("next", "reward")).tolist())), step=state["frames"]
            )
            progress.update(batch.numel())
            rate = (state["frames"] - start_frames) / (time.perf_counter() - clock)
            progress.set_postfix(reward=f"{mean_reward:+.3f}", steps_s=f"{rate:.2f}")
            if state["frames"] >= next_checkpoint:
                _checkpoint(folder, modules, loss, optimizer, buffer, state, config)
                export_policy(modules, loss, folder / EXPORT, _export_meta(state, config))
                next_checkpoint += train.checkpoint_every
            if state["frames"] >= next_eval:
                export_policy(modules, loss, folder / EXPORT, _export_meta(state, config))
                samples = cfg.push.samples or FALLBACK_SAMPLES
                plugin = LearnedPushPolicy(
                    folder / EXPORT, cfg.push_env.height_scale, cfg.fsp.distance, cfg.sim.transit_height, samples
                )
                scores = {
                    "policy_reward_per_push": policy_reward_per_push(eval_env, plugin, train.eval_episodes),
                    "plugin_reward_per_push": plugin_reward_per_push(eval_env, plugin, train.eval_episodes),
                }
                if "random_feasible_reward_per_push" not in reference:  # a run resumed from before it existed
                    reference.update(baselines(eval_env, train.eval_episodes, 1 + samples))
                for name, value in {**scores, **reference}.items():
                    logger.log_scalar(f"eval_{name}", value, step=state["frames"])
                plot_learning_curve(folder)
                next_eval += train.eval_every
            if interruption.happened:
                break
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
    export_policy(modules, loss, folder / EXPORT, _export_meta(state, config))
    plot_learning_curve(folder)
    interruption.report(folder, state["frames"], CHECKPOINT)
    print(f"trained {state['frames']} steps, {state['updates']} updates; checkpoint and {EXPORT} in {folder}")
    return folder


def store_executed(batch: TensorDictBase) -> TensorDictBase:
    """The transitions to store: with the wall projection, the action the env executed replaces the policy's (the
    reward and the next observation are that action's); without it, the batch as collected."""
    if ("next", EXECUTED) not in batch.keys(True):
        return batch
    batch.set("action", batch.get(("next", EXECUTED)))
    return batch.exclude(EXECUTED, ("next", EXECUTED))


def update(
    buffer: Any, modules: dict, loss: Any, optimizer: Any, updater: Any, device: torch.device, tau: float
) -> dict:
    """One SAC update on a sampled batch, then the target heads' and the target encoder's soft updates; returns
    the loss values."""
    batch = buffer.sample().to(device)
    batch = encode_batch(modules, batch)
    losses = loss(batch)
    total = losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]
    optimizer.zero_grad()
    total.backward()
    torch.nn.utils.clip_grad_norm_([p for group in optimizer.param_groups for p in group["params"]], GRAD_CLIP)
    optimizer.step()
    updater.step()
    soft_update(modules["target_encoder"], modules["encoder"].module, tau)
    return {key: float(value.detach()) for key, value in losses.items() if key.startswith("loss") or key == "alpha"}


def _export_meta(state: dict, config: dict) -> dict:
    return {"frames": state["frames"], "updates": state["updates"], "episodes": state["episodes"], "config": config}


def _checkpoint(folder: Path, modules: dict, loss: Any, optimizer: Any, buffer: Any, state: dict, config: dict) -> None:
    """The replay buffer first (``replay_<steps>/``), then the checkpoint that names it, then the older replays go:
    a resumed run continues with the transitions it had."""
    replay = save_replay(buffer, folder, state["frames"])
    save_atomic(
        {
            "kind": "mssearch-push-checkpoint",
            "replay": replay,
            "encoder": modules["encoder"].module.state_dict(),
            "target_encoder": modules["target_encoder"].state_dict(),
            "loss": loss_state(loss),
            "optimizer": optimizer.state_dict(),
            "counters": dict(state),
            "config": config,
        },
        folder / CHECKPOINT,
    )
    prune_replays(folder, replay)

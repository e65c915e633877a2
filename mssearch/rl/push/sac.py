"""``mssearch train push``: SAC (paper §IV-B, §VI-C) with TorchRL on the push sub-POMDP.

Factories build the env, the shared encoder, actor, twin critics and loss; :func:`train_push` plugs them into the
loop both trainers share (``mssearch/rl/common/loop.py``): one push per environment worker, stored, then
``sac.updates_per_step`` SAC updates per collected push.

Encoder sharing: TorchRL's SACLoss silently copies an encoder that is part of both the actor and the critics. Here
the encoder is *outside* the loss: each update encodes the batch once (``feature`` and ``("next", "feature")``),
the critics and the actor read the feature, and the actor loss sees it detached, so the one encoder is trained by
the critic loss (as in SAC-AE / DrQ) and is the very module the collector's policy uses. The TD target's
features come from a *target encoder*, a copy soft-updated with the critics' target heads (``sac.tau``), so
that the target critics see the features of the encoder they lag behind (docs/training.md: with the online
encoder there the critics diverged).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import Bounded, Unbounded
from torchrl.envs import EnvBase, GymWrapper
from torchrl.envs.libs.gym import default_info_dict_reader
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate

from mssearch.config import SacConfig
from mssearch.policies.learned.checkpoints import PUSH_KIND
from mssearch.policies.learned.networks import ActorHead, CriticHead, Encoder
from mssearch.policies.learned.observations import OBSERVATION
from mssearch.policies.learned.push import FALLBACK_SAMPLES, LearnedPushPolicy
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
from mssearch.rl.common.symmetry import D4Augmentation
from mssearch.rl.push.env import WallProjection, make_push_env
from mssearch.rl.push.evaluation import baselines, plugin_reward_per_push, policy_reward_per_push
from mssearch.spec import Experiment

EXECUTED = "executed_action"  # the info key of push_env.WallProjection, read into ("next", EXECUTED)
GRAD_CLIP = 10.0  # gradient-norm clip of each update: keeps one bad batch from blowing up the critics
EXPORT = "push_policy.pt"


class FeatureSACLoss(SACLoss):
    """SACLoss whose actor loss sees a detached ``feature``: only the critic loss trains the encoder."""

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        detached = tensordict.clone(False)
        detached.set("feature", tensordict.get("feature").detach())
        return super().actor_loss(detached)


def make_env(spec: Experiment, seed: int | None = None) -> EnvBase:
    """The push env of an experiment (in a worker process) for TorchRL: one PyBullet client per
    env, made in the process that steps it; with ``sac.wall_projection`` inside :class:`WallProjection`, whose
    executed action the wrapper reads into ``("next", "executed_action")``."""
    projected = (spec.sac or SacConfig()).wall_projection
    env = make_push_env(spec)
    env = GymWrapper(WallProjection(env) if projected else env)
    if projected:
        spec = Unbounded(shape=(6,), dtype=torch.float32)
        env.set_info_dict_reader(default_info_dict_reader([EXECUTED], spec=[spec]))
    return make_environment(env, seed)


def make_modules(action_spec: Any) -> dict[str, Any]:
    """Encoder, its target copy, actor (reads ``feature``), critic (reads ``feature`` and ``action``), collection
    policy."""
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


def make_loss(modules: dict[str, Any], sac: SacConfig) -> FeatureSACLoss:
    """Twin critics with delayed targets, automatic entropy from ``sac.alpha_init``, ``sac.gamma``."""
    loss = FeatureSACLoss(
        actor_network=modules["actor"],
        qvalue_network=modules["critic"],
        num_qvalue_nets=2,
        loss_function="l2",
        delay_qvalue=True,
        alpha_init=sac.alpha_init,
    )
    loss.make_value_estimator(gamma=sac.gamma)
    return loss


def random_transitions(size: int) -> TensorDictBase:
    """``size`` synthetic push transitions (random observations, actions and rewards, none terminal): what a
    benchmark or test of the update needs, without an env."""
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


def export_policy(modules: dict[str, Any], loss: Any, path: Path, meta: dict) -> None:
    """Inference weights only: encoder, actor head and the first critic head, the observation they were trained
    on (``observations.OBSERVATION``), whether with the wall projection, plus metadata."""
    # The loss holds the critics' parameters stacked (one row per critic), keyed like "module.net.0.weight".
    critic_state = {
        "net." + key.split("net.", 1)[1]: value.detach().clone()
        for key, value in loss.qvalue_network_params[0].flatten_keys(".").items()
    }
    save_atomic(
        {
            "kind": PUSH_KIND,
            "observation": OBSERVATION,
            "wall_projection": bool(meta.get("config", {}).get("sac", {}).get("wall_projection", False)),
            "encoder": modules["encoder"].module.state_dict(),
            "actor": modules["actor"].module[0].module.state_dict(),
            "critic": critic_state,
            "meta": meta,
        },
        path,
    )


class Sac:
    """SAC in the shared loop (:class:`~mssearch.rl.common.loop.Algorithm`): modules, loss, optimizer, target updates,
    checkpoints, exports and the periodic evaluation of the plug-in against random pushes and the FSP."""

    def __init__(self, spec: Experiment, run: Run) -> None:
        self.spec, self.run, self.sac = spec, run, spec.sac
        self.modules = make_modules(Bounded(low=-1.0, high=1.0, shape=(6,)))
        self.loss = make_loss(self.modules, spec.sac)
        for module in (self.modules["encoder"], self.modules["target_encoder"], self.loss):
            module.to(run.device)
        parameters = list(self.modules["encoder"].parameters()) + list(self.loss.parameters())
        self.optimizer = torch.optim.Adam(parameters, lr=spec.sac.lr)
        self.updater = SoftUpdate(self.loss, tau=spec.sac.tau)
        self.buffer = make_replay_buffer(
            spec.sac.buffer_size, spec.sac.batch_size, D4Augmentation() if spec.sac.symmetry else None
        )
        self.eval_env = make_push_env(spec)
        self.reference: dict[str, float] = {}

    def resume(self, path: str, state: dict) -> None:
        checkpoint = load_checkpoint(path)
        self.modules["encoder"].module.load_state_dict(checkpoint["encoder"])
        # Checkpoints from before the target encoder existed resume with a fresh copy of the encoder.
        self.modules["target_encoder"].load_state_dict(checkpoint.get("target_encoder", checkpoint["encoder"]))
        self.loss.load_state_dict(checkpoint["loss"], strict=False)
        self.optimizer.load_state_dict(checkpoint["optimizer"])
        state.update(checkpoint["counters"])
        load_replay(self.buffer, path, checkpoint.get("replay"))

    def store(self, batch: TensorDictBase) -> TensorDictBase:
        return store_executed(batch)

    def collected(self, steps: int) -> dict[str, float]:
        return {}

    def update(self, sample: TensorDictBase) -> dict[str, float]:
        return update(sample, self.modules, self.loss, self.optimizer, self.updater, self.sac.tau)

    def save(self, state: dict) -> None:
        state["baselines"] = self.reference
        _checkpoint(self.run.folder, self.modules, self.loss, self.optimizer, self.buffer, state, self.run.config)
        export_policy(self.modules, self.loss, self.run.folder / EXPORT, _export_meta(state, self.run.config))
        plot_learning_curve(self.run.folder)

    def evaluate(self, state: dict) -> dict[str, float]:
        """The deterministic policy and the plug-in (with its wall fallback) on the validation heaps, beside the
        baselines, measured once per run."""
        export_policy(self.modules, self.loss, self.run.folder / EXPORT, _export_meta(state, self.run.config))
        plugin = LearnedPushPolicy(
            self.run.folder / EXPORT,
            self.spec.setup.section("fsp").distance,
            self.spec.world.cell.transit_height,
            FALLBACK_SAMPLES,
        )
        heaps = self.run.train.eval_episodes
        scores = {
            "policy_reward_per_push": policy_reward_per_push(self.eval_env, plugin, heaps),
            "plugin_reward_per_push": plugin_reward_per_push(self.eval_env, plugin, heaps),
        }
        if "random_feasible_reward_per_push" not in self.reference:  # a run resumed from before it existed
            self.reference.update(baselines(self.eval_env, heaps, 1 + FALLBACK_SAMPLES))
        return {**scores, **self.reference}

    def close(self) -> None:
        self.eval_env.close()


def train_push(spec: Experiment) -> Path:
    """Run (or resume) SAC training; checkpoints, metrics and the exported policy go into the run dir."""
    run = start_run(spec)
    sac = Sac(spec, run)
    settings, env = spec.sac, spec.push_env
    state = {"frames": 0, "updates": 0, "episodes": 0}
    if run.train.resume:
        sac.resume(run.train.resume, state)
    conditions = {"heap": env.heap, "pushes": env.pushes, "heaps": run.train.eval_episodes}
    sac.reference = resumed_baselines(state, conditions)
    total = settings.episodes * env.pushes
    collector = make_collector(run, make_env, sac.modules["policy"], state["frames"], total, settings.init_random_steps)
    schedule = Schedule(
        total=total,
        init_random_steps=settings.init_random_steps,
        updates_per_step=settings.updates_per_step,
        batch_size=settings.batch_size,
        checkpoint_every=settings.checkpoint_every,
        eval_every=settings.eval_every,
    )
    try:
        train_loop(run, collector, sac.buffer, make_logger(run, "push"), sac, state, schedule, "train push")
    finally:
        sac.close()
    return run.folder


def store_executed(batch: TensorDictBase) -> TensorDictBase:
    """The transitions to store: with the wall projection, the action the env executed replaces the policy's (the
    reward and the next observation are that action's); without it, the batch as collected."""
    if ("next", EXECUTED) not in batch.keys(True):
        return batch
    batch.set("action", batch.get(("next", EXECUTED)))
    return batch.exclude(EXECUTED, ("next", EXECUTED))


def update(
    batch: TensorDictBase, modules: dict, loss: Any, optimizer: Any, updater: Any, tau: float
) -> dict[str, float]:
    """One SAC update on a sampled batch, then the target heads' and the target encoder's soft updates; returns
    the loss values."""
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
    save_checkpoint(
        folder / CHECKPOINT,
        "mssearch-push-checkpoint",
        buffer,
        state,
        config,
        encoder=modules["encoder"].module.state_dict(),
        target_encoder=modules["target_encoder"].state_dict(),
        loss=loss_state(loss),
        optimizer=optimizer.state_dict(),
    )

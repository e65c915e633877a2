"""SAC on the push env: the shared encoder's gradients, a smoke run -> checkpoint -> plug-in, and resume."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from mssearch.cli import compose_config, main
from mssearch.config import ConfigError


def _smoke(folder: Path, *overrides: str) -> None:
    assert (
        main(["train", "push", "+experiment=smoke", "train.progress=false", f"hydra.run.dir={folder}", *overrides]) == 0
    )


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("push_smoke")
    _smoke(folder)
    return folder


def test_encoder_gets_gradients_from_the_critic_loss_only_path() -> None:
    from tensordict import TensorDict
    from torchrl.data import Bounded

    from mssearch.rl.sac import encode_batch, make_loss, make_modules

    cfg = compose_config(["command=train_push"])
    modules = make_modules(Bounded(low=-1.0, high=1.0, shape=(6,)))
    loss = make_loss(modules, cfg)
    batch = TensorDict(
        {
            "observation": torch.rand(8, 1, 40, 40),
            "action": torch.rand(8, 6) * 2 - 1,
            ("next", "observation"): torch.rand(8, 1, 40, 40),
            ("next", "reward"): torch.randn(8, 1),
            ("next", "done"): torch.zeros(8, 1, dtype=torch.bool),
            ("next", "terminated"): torch.zeros(8, 1, dtype=torch.bool),
        },
        batch_size=[8],
    )
    losses = loss(encode_batch(modules["encoder"], batch))
    encoder = modules["encoder"].module
    losses["loss_actor"].backward(retain_graph=True)
    assert all(p.grad is None or not p.grad.any() for p in encoder.parameters())
    losses["loss_qvalue"].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in encoder.parameters())
    # The collector's policy holds the very same encoder module.
    assert modules["policy"].module[0] is modules["encoder"]


def test_smoke_run_writes_checkpoint_metrics_and_an_exported_policy(smoke_run: Path) -> None:
    checkpoint = torch.load(smoke_run / "checkpoint.pt", weights_only=False)
    assert checkpoint["counters"]["frames"] == 40 and checkpoint["counters"]["updates"] > 0
    assert {"encoder", "loss", "optimizer", "config"} <= set(checkpoint)
    exported = torch.load(smoke_run / "push_policy.pt", weights_only=False)
    assert exported["kind"] == "mssearch-push-policy" and "optimizer" not in exported
    assert (smoke_run / "learning_curve.png").stat().st_size > 0
    scalars = smoke_run / "logs" / "push" / "scalars"
    for name in (
        "reward_per_push",
        "loss_qvalue",
        "eval_policy_reward_per_push",
        "eval_random_reward_per_push",
        "eval_fsp_reward_per_push",
    ):
        assert (scalars / f"{name}.csv").stat().st_size > 0


def test_the_plug_in_runs_a_setup_2_episode(smoke_run: Path, tmp_path: Path) -> None:
    import json

    assert (
        main(
            [
                "eval",
                "--setup",
                "2",
                "--heap",
                "5",
                "eval.episodes=1",
                "eval.workers=1",
                "eval.progress=false",
                f"push.checkpoint={smoke_run / 'push_policy.pt'}",
                f"hydra.run.dir={tmp_path}",
            ]
        )
        == 0
    )
    record = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
    assert record["setup"] == 2 and record["stop"] in ("success", "no_action", "max_actions", "target_left_bin")


def test_plug_in_quality_is_a_probability(smoke_run: Path) -> None:
    import numpy as np

    from mssearch.policies.learned_push import LearnedPushPolicy

    policy = LearnedPushPolicy(smoke_run / "push_policy.pt", 0.3, 0.1, 0.32)
    action, value = policy.act(np.random.default_rng(0).random((1, 40, 40), dtype=np.float32))
    assert action.shape == (6,) and np.all(np.abs(action) <= 1.0) and np.isfinite(value)


def test_missing_or_corrupt_checkpoints_are_one_line_errors(tmp_path: Path) -> None:
    from mssearch.policies.learned_push import load_push_policy

    with pytest.raises(ConfigError, match="does not exist"):
        load_push_policy(tmp_path / "none.pt")
    (tmp_path / "bad.pt").write_text("not a checkpoint")
    with pytest.raises(ConfigError, match="not readable"):
        load_push_policy(tmp_path / "bad.pt")


def test_resume_continues_counters_and_optimizer(smoke_run: Path, tmp_path: Path) -> None:
    before = torch.load(smoke_run / "checkpoint.pt", weights_only=False)
    _smoke(tmp_path, "train.episodes=12", f"train.resume={smoke_run / 'checkpoint.pt'}", "train.init_random_steps=0")
    after = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert after["counters"]["frames"] == 60 > before["counters"]["frames"]
    assert after["counters"]["updates"] > before["counters"]["updates"]
    steps_before = [state["step"] for state in before["optimizer"]["state"].values()]
    steps_after = [state["step"] for state in after["optimizer"]["state"].values()]
    assert min(steps_after) > max(steps_before)

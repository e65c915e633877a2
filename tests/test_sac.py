"""SAC on the push env: the shared encoder's gradients, a smoke run -> checkpoint -> plug-in, and resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from mssearch.cli import experiment_for, main
from mssearch.config import ConfigError
from mssearch.eval.records import read_records
from tests.conftest import assert_stop_is_consistent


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
    from torchrl.data import Bounded

    from mssearch.rl.push.sac import encode_batch, make_loss, make_modules, random_transitions

    cfg = experiment_for(["command=train_push"])
    modules = make_modules(Bounded(low=-1.0, high=1.0, shape=(6,)))
    loss = make_loss(modules, cfg.sac)
    batch = random_transitions(8)
    losses = loss(encode_batch(modules, batch))
    encoder = modules["encoder"].module
    losses["loss_actor"].backward(retain_graph=True)
    assert all(p.grad is None or not p.grad.any() for p in encoder.parameters())
    losses["loss_qvalue"].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in encoder.parameters())
    assert all(p.grad is None for p in modules["target_encoder"].parameters())
    # The collector's policy holds the very same encoder module.
    assert modules["policy"].module[0] is modules["encoder"]


def test_td_targets_use_a_target_encoder_that_follows_the_encoder_by_tau() -> None:
    """The next-state features come from the target encoder, which after an update has moved by ``tau`` of the
    way to the updated encoder (and not at all without the update)."""
    from tensordict import TensorDict
    from torchrl.data import Bounded, LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.objectives import SoftUpdate

    from mssearch.rl.push.sac import encode_batch, make_loss, make_modules, random_transitions, update

    cfg = experiment_for(["command=train_push"])
    modules = make_modules(Bounded(low=-1.0, high=1.0, shape=(6,)))
    loss = make_loss(modules, cfg.sac)
    target, online = modules["target_encoder"], modules["encoder"].module
    assert target is not online
    for p in target.parameters():  # make the two differ, so that the features tell which one was used
        p.data.add_(0.1)
    batch = TensorDict(
        {"observation": torch.rand(4, 1, 40, 40), ("next", "observation"): torch.rand(4, 1, 40, 40)}, batch_size=[4]
    )
    encoded = encode_batch(modules, batch)
    assert torch.equal(encoded.get(("next", "feature")), target(batch.get(("next", "observation"))))
    assert not torch.equal(encoded.get(("next", "feature")), online(batch.get(("next", "observation"))).detach())
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(16), batch_size=8)
    buffer.extend(random_transitions(16))
    before = [p.detach().clone() for p in target.parameters()]
    optimizer = torch.optim.Adam(list(online.parameters()) + list(loss.parameters()), lr=1e-3)
    update(buffer.sample(), modules, loss, optimizer, SoftUpdate(loss, tau=0.25), 0.25)
    for old, new, source in zip(before, target.parameters(), online.parameters()):
        assert torch.allclose(new, 0.75 * old + 0.25 * source, atol=1e-6)
    assert any(not torch.equal(old, new) for old, new in zip(before, target.parameters()))


def test_smoke_run_writes_checkpoint_metrics_and_an_exported_policy(smoke_run: Path) -> None:
    checkpoint = torch.load(smoke_run / "checkpoint.pt", weights_only=False)
    assert checkpoint["counters"]["frames"] == 40 and checkpoint["counters"]["updates"] > 0
    assert {"encoder", "loss", "optimizer", "config"} <= set(checkpoint)
    exported = torch.load(smoke_run / "push_policy.pt", weights_only=False)
    assert exported["kind"] == "mssearch-push-policy" and "optimizer" not in exported
    assert (smoke_run / "learning_curve.png").stat().st_size > 0
    scalars = smoke_run / "logs" / "push" / "scalars"
    # One return per finished episode (TorchRL's RewardSum): 8 episodes of 5 pushes, unless an OOI left the bin.
    lengths = [float(line.split(",")[1]) for line in (scalars / "episode_length.csv").read_text().splitlines()]
    assert len(lengths) == checkpoint["counters"]["episodes"] and set(lengths) <= {1.0, 2.0, 3.0, 4.0, 5.0}
    assert len((scalars / "episode_return.csv").read_text().splitlines()) == len(lengths) >= 8
    for name in (
        "reward",
        "loss_qvalue",
        "eval_policy_reward_per_push",
        "eval_plugin_reward_per_push",
        "eval_random_reward_per_push",
        "eval_random_feasible_reward_per_push",
        "eval_fsp_reward_per_push",
    ):
        assert (scalars / f"{name}.csv").stat().st_size > 0


def test_the_plug_in_runs_a_setup_2_episode(smoke_run: Path, tmp_path: Path) -> None:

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
    record = read_records(tmp_path / "episodes.jsonl")[0]
    assert record.setup == 2 and record.actions and record.actions[0].push_planning_ms > 0
    assert_stop_is_consistent(record, 25)


def test_plug_in_quality_is_a_probability(smoke_run: Path) -> None:
    import numpy as np

    from mssearch.policies.learned.push import LearnedPushPolicy

    policy = LearnedPushPolicy(smoke_run / "push_policy.pt", 0.1, 0.32)
    action, value = policy.act(np.random.default_rng(0).random((1, 40, 40), dtype=np.float32))
    assert action.shape == (6,) and np.all(np.abs(action) <= 1.0) and np.isfinite(value)


def test_plug_in_traced_forward_is_the_modules_arithmetic(smoke_run: Path) -> None:
    """The traced candidates equal encoder -> actor -> critic run eagerly (float64), rounded to the plug-in's grids,
    for no draws and for all of them, and follow the modules' parameters when they change (the trace shares them)."""
    import numpy as np

    from mssearch.policies.learned.numerics import ACTION_GRID, NETWORK_DTYPE, PUSH_VALUE_GRID, on_grid
    from mssearch.policies.learned.push import LearnedPushPolicy, _Candidates

    policy = LearnedPushPolicy(smoke_run / "push_policy.pt", 0.1, 0.32, samples=16)
    observation = np.random.default_rng(1).random((1, 40, 40), dtype=np.float32)
    eager = _Candidates(policy.encoder, policy.actor, policy.critic).eval()  # the module the plug-in traces, untraced

    for samples in (0, 16):
        actions, values = policy.candidates(observation, samples)
        assert actions.shape == (1 + samples, 6) and values.shape == (1 + samples,)
        with torch.no_grad():
            expected = eager(torch.from_numpy(observation)[None].to(NETWORK_DTYPE), policy.draws[:samples])
        expected_actions, expected_values = (tensor.numpy() for tensor in expected)
        assert np.array_equal(actions, on_grid(expected_actions, ACTION_GRID))
        assert np.array_equal(values, on_grid(expected_values, PUSH_VALUE_GRID))
    _fix_action(policy, [0.5, -0.5, 0.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(policy.act(observation)[0], [0.5, -0.5, 0.0, 1.0, 0.0, 1.0], atol=ACTION_GRID)


def test_missing_or_corrupt_checkpoints_are_one_line_errors(tmp_path: Path) -> None:
    from mssearch.policies.learned.push import load_push_policy

    with pytest.raises(ConfigError, match="does not exist"):
        load_push_policy(tmp_path / "none.pt")
    (tmp_path / "bad.pt").write_text("not a checkpoint")
    with pytest.raises(ConfigError, match="not readable"):
        load_push_policy(tmp_path / "bad.pt")


def test_resume_continues_counters_and_optimizer(smoke_run: Path, tmp_path: Path) -> None:
    before = torch.load(smoke_run / "checkpoint.pt", weights_only=False)
    _smoke(tmp_path, "sac.episodes=12", f"train.resume={smoke_run / 'checkpoint.pt'}", "sac.init_random_steps=0")
    after = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert after["counters"]["frames"] == 60 > before["counters"]["frames"]
    assert after["counters"]["updates"] > before["counters"]["updates"]
    steps_before = [state["step"] for state in before["optimizer"]["state"].values()]
    steps_after = [state["step"] for state in after["optimizer"]["state"].values()]
    assert min(steps_after) > max(steps_before)
    # The replay buffer went on from what it held: its first transitions, then the resumed run's.
    assert before["replay"]["size"] == before["counters"]["frames"] and after["replay"]["size"] == 60
    old, new = _replay(smoke_run, before), _replay(tmp_path, after)
    assert (old[:40] == new[:40]).all() and len(new) == 60
    assert [path.name for path in tmp_path.glob("replay_*")] == ["replay_60"]  # the older ones pruned


def _replay(folder: Path, checkpoint: dict):
    """The transitions of the replay buffer that a checkpoint names."""
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(1000))
    buffer.loads(folder / checkpoint["replay"]["folder"])
    return buffer[: len(buffer)]


def _fix_action(policy, action) -> None:
    """Make the actor's deterministic action ``action`` for every observation (zero weights, bias = atanh)."""
    last = policy.actor.net[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias[:6] = torch.atanh(torch.as_tensor(action, dtype=torch.float32).clamp(-0.999, 0.999))


def test_the_first_signal_only_flags_the_interruption_and_a_second_interrupts() -> None:
    import os
    import signal

    from mssearch.rl.common.loop import Interruption

    before = signal.getsignal(signal.SIGTERM)
    interruption = Interruption()
    os.kill(os.getpid(), signal.SIGTERM)
    assert interruption.happened
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
    assert signal.getsignal(signal.SIGTERM) is before  # the second signal restored the handlers
    Interruption().restore()
    assert signal.getsignal(signal.SIGTERM) is before


@pytest.mark.slow
def test_sigterm_writes_a_final_checkpoint_that_resumes(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    folder = tmp_path / "run"
    command = [sys.executable, "-m", "mssearch.cli", "train", "push", "+experiment=smoke", "train.progress=false"]
    # No periodic checkpoint or evaluation is due: only the interruption can write one.
    settings = ["sac.episodes=400", "sac.checkpoint_every=100000", "sac.eval_every=100000"]
    process = subprocess.Popen(
        [*command, *settings, f"hydra.run.dir={folder}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    rewards = folder / "logs" / "push" / "scalars" / "reward.csv"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and process.poll() is None:
        if rewards.is_file() and len(rewards.read_text().splitlines()) >= 25:
            break
        time.sleep(0.5)
    assert process.poll() is None, process.communicate()[0][-2000:]
    process.send_signal(signal.SIGTERM)
    output = process.communicate(timeout=120)[0]
    assert process.returncode == 130, output[-2000:]
    checkpoint = torch.load(folder / "checkpoint.pt", weights_only=False)
    frames = checkpoint["counters"]["frames"]
    assert 25 <= frames < 2000 and checkpoint["counters"]["updates"] > 0
    assert f"interrupted at step {frames}; resume with train.resume={folder / 'checkpoint.pt'}" in output
    assert torch.load(folder / "push_policy.pt", weights_only=False)["kind"] == "mssearch-push-policy"
    resumed = tmp_path / "resumed"
    _smoke(resumed, f"train.resume={folder / 'checkpoint.pt'}", f"sac.episodes={frames // 5 + 2}")
    assert torch.load(resumed / "checkpoint.pt", weights_only=False)["counters"]["frames"] == (frames // 5 + 2) * 5


def test_plug_in_falls_back_to_a_feasible_push_when_its_own_meets_a_wall(smoke_run: Path, world, cfg) -> None:
    import math

    import numpy as np

    from mssearch.perception.crops import mask_centre
    from mssearch.perception.scene import observe
    from mssearch.policies.geometry import hand_clear_of_bin
    from mssearch.policies.learned.observations import projection_offsets, push_from_action
    from mssearch.policies.learned.push import LearnedPushPolicy
    from mssearch.sim.objects import builtin_kinds

    kind = next(kind for kind in builtin_kinds() if kind.name == "tomato_soup_can")
    world.arrange([(kind, [0.64, 0.19, 0.08], [0.0, 0.0, 0.0, 1.0])])  # near the bin's +x/+y corner
    scene = observe(world, world.render(), 1)
    centre = mask_centre(scene.masks[world.target])
    policy = LearnedPushPolicy(smoke_run / "push_policy.pt", 0.1, 0.32, samples=16)
    assert policy.offsets is not None  # trained with the wall projection (the default)
    policy.offsets = None  # first, as a policy trained without it: the fallback alone
    blocked = None
    for angle in np.linspace(-math.pi, math.pi, 8, endpoint=False):  # crop-edge starts, pushing outwards
        action = np.array([math.cos(angle), math.sin(angle), math.sin(angle), math.cos(angle), 0.0, 1.0])
        start, direction, yaw = push_from_action(scene, centre, action, 0.32)
        end = start[:2] + 0.1 * np.array([math.cos(direction), math.sin(direction)])
        if not hand_clear_of_bin(scene, (start[:2], end), yaw, float(start[2])):
            blocked = action
            break
    assert blocked is not None, "no push from the corner meets a wall"
    _fix_action(policy, blocked)
    plan = policy.plan(scene, world.target)
    assert plan is not None and 0.0 < plan.quality < 1.0
    assert hand_clear_of_bin(
        scene,
        (plan.start[:2], np.add(plan.start[:2], [0.1 * math.cos(plan.direction), 0.1 * math.sin(plan.direction)])),
        plan.yaw,
        plan.start[2],
    )
    assert policy.plan(scene, world.target) == plan  # the same observation, the same push
    policy.samples = 0
    assert policy.plan(scene, world.target) is None  # without the fallback: infeasible
    # A policy trained with the wall projection gets its push projected clear of the wall, as in training.
    policy.offsets = projection_offsets()
    projected = policy.plan(scene, world.target)
    assert projected is not None and projected == policy.plan(scene, world.target)
    end = np.add(projected.start[:2], [0.1 * math.cos(projected.direction), 0.1 * math.sin(projected.direction)])
    assert hand_clear_of_bin(scene, (projected.start[:2], end), projected.yaw, projected.start[2])


def test_an_export_trained_with_the_wall_projection_is_projected(smoke_run: Path, tmp_path: Path) -> None:
    from mssearch.policies.learned.push import LearnedPushPolicy

    payload = torch.load(smoke_run / "push_policy.pt", weights_only=False)
    assert payload["wall_projection"] and payload["meta"]["config"]["sac"]["wall_projection"]  # train push's default
    payload["wall_projection"] = False
    torch.save(payload, tmp_path / "unprojected.pt")
    assert LearnedPushPolicy(smoke_run / "push_policy.pt", 0.1, 0.32).offsets is not None
    assert LearnedPushPolicy(tmp_path / "unprojected.pt", 0.1, 0.32).offsets is None
    # An export from before the flag names it in its config's train section.
    del payload["wall_projection"]
    payload["meta"]["config"] = {"train": {"wall_projection": True}}
    torch.save(payload, tmp_path / "older.pt")
    assert LearnedPushPolicy(tmp_path / "older.pt", 0.1, 0.32).offsets is not None


def test_plug_in_observes_what_its_policy_was_trained_on(smoke_run: Path, tmp_path: Path, world) -> None:
    """An export names its observation; one from before the walls joined it (no name) gets the plain height
    crop, an unknown name is a one-line error."""
    import numpy as np

    from mssearch.perception.crops import mask_centre
    from mssearch.perception.scene import observe
    from mssearch.policies.learned.observations import OBSERVATION, height_crop, push_observation
    from mssearch.policies.learned.push import LearnedPushPolicy
    from mssearch.sim.objects import builtin_kinds

    payload = torch.load(smoke_run / "push_policy.pt", weights_only=False)
    assert payload["observation"] == OBSERVATION
    kind = next(kind for kind in builtin_kinds() if kind.name == "tomato_soup_can")
    world.arrange([(kind, [0.64, 0.19, 0.08], [0.0, 0.0, 0.0, 1.0])])  # near a corner: the two crops differ
    scene = observe(world, world.render(), 1)
    centre = mask_centre(scene.masks[world.target])
    current = LearnedPushPolicy(smoke_run / "push_policy.pt", 0.1, 0.32)
    assert np.array_equal(current.observation(scene, centre), push_observation(scene, centre, 0.3))
    del payload["observation"]
    torch.save(payload, tmp_path / "old.pt")
    old = LearnedPushPolicy(tmp_path / "old.pt", 0.1, 0.32)
    assert np.array_equal(old.observation(scene, centre), height_crop(scene, centre, 0.3))
    assert not np.array_equal(height_crop(scene, centre, 0.3), push_observation(scene, centre, 0.3))
    payload["observation"] = "rgb"
    torch.save(payload, tmp_path / "odd.pt")
    with pytest.raises(ConfigError, match="observes 'rgb'"):
        LearnedPushPolicy(tmp_path / "odd.pt", 0.1, 0.32)


def test_push_comparison_puts_every_policy_on_the_same_heaps(smoke_run: Path) -> None:
    from mssearch.policies.learned.push import LearnedPushPolicy
    from mssearch.rl.push.env import make_push_env
    from mssearch.rl.push.evaluation import compare

    env = make_push_env(experiment_for(["command=train_push", "push_env.heap=4"]))
    try:
        table = compare(env, LearnedPushPolicy(smoke_run / "push_policy.pt", 0.1, 0.32, samples=16), 1)
    finally:
        env.close()
    rows = table.set_index("policy")
    assert len(rows) == 8 and (rows["heaps"] == 1).all() and rows["executed"].between(0, 1).all()
    # Walls refuse pushes; the wall check lets the plug-in and the filtered random pushes through more often.
    assert rows.loc["learned + wall fallback (16 draws)", "executed"] >= rows.loc["learned, deterministic", "executed"]
    assert rows.loc["random, first of 17 clear of the walls", "executed"] >= rows.loc["random", "executed"]
    projected = rows.loc["learned, projected clear of the walls (as trained)", "executed"]
    assert projected >= rows.loc["learned, deterministic", "executed"]
    penalty = env.settings.infeasible_penalty
    assert (rows["reward_per_push"] >= penalty).all()


def test_the_critic_planner_picks_the_clear_draw_it_values_most(smoke_run: Path) -> None:
    """push_eval.critic_best: of its fresh uniform draws, the clear one with the highest Q (here a stand-in critic
    that prefers pushes starting near the OOI), never one that meets a wall; the policy's ``values`` are the
    critic's Q of the given actions, as in ``candidates``."""
    from mssearch.policies.learned.observations import clear_push_from_action
    from mssearch.policies.learned.push import LearnedPushPolicy
    from mssearch.rl.push.env import make_push_env
    from mssearch.rl.push.evaluation import critic_best

    policy = LearnedPushPolicy(smoke_run / "push_policy.pt", 0.1, 0.32, samples=8)
    observation = np.random.default_rng(0).random((1, 40, 40), dtype=np.float32)
    _, values = policy.candidates(observation)
    assert np.allclose(policy.values(observation, policy.draws.numpy()), values[1:], atol=1e-5)

    env = make_push_env(experiment_for(["command=train_push", "push_env.heap=6"]))
    height, distance = env.world.config.transit_height, env.fsp.distance

    class NearFirst:
        """Values a push that meets a wall most of all (so only the wall check keeps it out), else nearness."""

        def observation(self, scene, centre):
            return observation

        def values(self, observation, actions):
            blocked = [clear_push_from_action(env._scene, env._centre, a, height, distance) is None for a in actions]
            return np.where(blocked, 100.0, -np.hypot(actions[:, 0], actions[:, 1]))

    try:
        env.reset(seed=3)
        chosen = critic_best(NearFirst(), np.random.default_rng(5), 32)(env, observation)
        draws = np.random.default_rng(5).uniform(-1, 1, (32, 6)).astype(np.float32)
        clear = [clear_push_from_action(env._scene, env._centre, a, height, distance) is not None for a in draws]
        assert 0 < sum(clear) < 32  # the heap has both kinds of draw, so the filter is exercised
        assert clear_push_from_action(env._scene, env._centre, chosen, height, distance) is not None
        radius = np.hypot(draws[:, 0], draws[:, 1])
        assert np.allclose(chosen, draws[np.asarray(clear)][np.argmin(radius[np.asarray(clear)])])
    finally:
        env.close()


def test_with_the_wall_projection_the_executed_action_is_stored() -> None:
    """The TorchRL env reads the executed action into ("next", "executed_action"), specs still check, and the
    transitions stored carry it as their action."""
    from torchrl.envs import check_env_specs

    from mssearch.rl.push.sac import EXECUTED, make_env, store_executed

    cfg = experiment_for(["command=train_push", "sac.wall_projection=true", "push_env.heap=4"])
    env = make_env(cfg, seed=3)
    try:
        check_env_specs(env)
        rollout = env.rollout(3, break_when_any_done=False)
    finally:
        env.close()
    # The episode statistics the training loop logs: the running return and the step count of the episode.
    assert not rollout.get(("next", "done")).any()
    rewards = rollout.get(("next", "reward")).reshape(-1)
    assert torch.allclose(rollout.get(("next", "episode_reward")).reshape(-1), rewards.cumsum(0))
    assert rollout.get(("next", "step_count")).reshape(-1).tolist() == [1, 2, 3]
    executed = rollout.get(("next", EXECUTED)).clone()
    stored = store_executed(rollout)
    assert torch.equal(stored.get("action"), executed)
    assert EXECUTED not in stored.keys() and ("next", EXECUTED) not in stored.keys(True)
    plain = rollout.exclude(EXECUTED, ("next", EXECUTED))
    assert store_executed(plain) is plain  # without the projection: stored as collected

"""The push sub-POMDP environment: specs, seeding, and the reward's sign in physics."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mssearch.rl  # noqa: F401  (registers mssearch/Push-v0)
from mssearch.cli import experiment_for
from mssearch.perception.free_space import push_reward
from mssearch.policies.learned.observations import decode_action
from mssearch.rl.push.env import PushEnv, make_push_env
from mssearch.sim import primitives
from mssearch.sim.objects import builtin_kinds

KINDS = {kind.name: kind for kind in builtin_kinds()}


@pytest.fixture(scope="module")
def env():
    built = gymnasium.make("mssearch/Push-v0")
    yield built.unwrapped
    built.close()


def test_gymnasium_checker_passes(env: PushEnv) -> None:
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (1, 40, 40) and env.action_space.shape == (6,)


def test_torchrl_specs_pass() -> None:
    from torchrl.envs import GymWrapper, check_env_specs

    wrapped = GymWrapper(make_push_env(experiment_for(["command=train_push"])))
    check_env_specs(wrapped)
    assert wrapped.action_spec.shape[-1] == 6
    wrapped.close()


def test_same_seed_same_episode(env: PushEnv) -> None:
    actions = np.random.default_rng(0).uniform(-1, 1, size=(3, 6)).astype(np.float32)

    def episode() -> tuple[list[np.ndarray], list[float]]:
        observation, info = env.reset(seed=42)
        observations, rewards = [observation], []
        for action in actions:
            observation, reward, *_ = env.step(action)
            observations.append(observation)
            rewards.append(reward)
        return observations, rewards

    first, again = episode(), episode()
    assert all(np.array_equal(a, b) for a, b in zip(first[0], again[0]))
    assert first[1] == again[1]
    other, _ = env.reset(seed=43)
    assert not np.array_equal(other, first[0][0])


def test_episode_lasts_the_configured_pushes(env: PushEnv) -> None:
    env.reset(seed=1)
    flags = [env.step(env.action_space.sample())[3] for _ in range(env.settings.pushes)]
    assert flags[-1] or not env.world.in_bin(env.ooi)
    assert not any(flags[:-1])


def test_decode_action_angles() -> None:
    x, y, push, yaw = decode_action(np.array([0.5, -0.5, 1.0, 0.0, 0.0, -1.0]))
    assert (x, y) == (0.5, -0.5) and push == pytest.approx(math.pi / 2) and abs(yaw) == pytest.approx(math.pi)


def _yaw(angle: float) -> list[float]:
    return [0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]


@pytest.mark.parametrize("away, positive", [(True, True), (False, False)])
def test_reward_sign_clearing_vs_packing(env: PushEnv, away: bool, positive: bool) -> None:
    """A can beside a box: pushing it away from the box clears space (reward > 0), towards it packs (< 0)."""
    world = env.world
    world.arrange(
        [
            (KINDS["tomato_soup_can"], [0.5, 0.02, 0.08], _yaw(0.0)),
            (KINDS["potted_meat_can"], [0.5, 0.12, 0.08], _yaw(0.0)),
        ]
    )
    env.ooi = world.target
    env._update(env._observe())
    before = env._free_space(env._scene)
    direction = -math.pi / 2 if away else math.pi / 2
    heading = np.array([math.cos(direction), math.sin(direction), 0.0])
    start = world.pose(world.target)[0] - 0.06 * heading
    start[2] = world.bin.floor_top + 0.03
    outcome = primitives.push(world, start, direction, direction + math.pi / 2, 0.06 if not away else 0.1)
    assert outcome.executed
    after = env._free_space(env._observe())
    reward = push_reward(before, after, world.target)
    assert (reward > 0) == positive and abs(reward) > 0.05


def test_push_pixels_are_where_the_world_push_starts_and_ends(env: PushEnv) -> None:
    from mssearch.policies.learned.observations import push_from_action, push_pixels

    env.reset(seed=3)
    scene = env._scene
    for action in np.random.default_rng(0).uniform(-1, 1, (5, 6)):
        start, direction, _ = push_from_action(scene, env._centre, action, env.world.config.transit_height)
        start_uv, end_uv = push_pixels(scene, env._centre, action, float(start[2]), 0.1)
        depth = scene.camera_height - float(start[2])
        end = start[:2] + 0.1 * np.array([math.cos(direction), math.sin(direction)])
        assert np.allclose(scene.world_point(*start_uv, depth)[:2], start[:2], atol=1e-6)
        assert np.allclose(scene.world_point(*end_uv, depth)[:2], end, atol=1e-3)


def test_observation_shows_what_lies_outside_the_bin_floor_as_walls(env: PushEnv) -> None:
    """Near a wall the crop reaches past the bin's floor: there the observation is 1 (a wall the full height of
    the scale), where the plain height crop shows the table as empty floor; on the floor both agree."""
    import cv2

    from mssearch.perception.crops import OBSERVATION_SIZE, crop, crop_size_for
    from mssearch.policies.learned.observations import HEIGHT_SCALE, height_crop, push_observation

    env.world.arrange([(KINDS["tomato_soup_can"], [0.64, 0.19, 0.08], _yaw(0.0))])  # the bin's +x/+y corner
    env.ooi = env.world.target
    env._update(env._observe())
    scene, scale = env._scene, HEIGHT_SCALE
    observed, plain = push_observation(scene, env._centre, scale)[0], height_crop(scene, env._centre, scale)[0]
    size = crop_size_for(scene.depth.shape[1])
    floor_share = cv2.resize(
        crop(scene.bin_bottom.astype(np.float32), env._centre, size, 0.0),
        (OBSERVATION_SIZE, OBSERVATION_SIZE),
        interpolation=cv2.INTER_AREA,
    )
    outside, inside = floor_share == 0.0, floor_share == 1.0
    assert outside.sum() > 100 and inside.sum() > 100  # the corner puts a good part of the crop off the floor
    assert np.all(observed[outside] == 1.0) and plain[outside].min() < 0.5
    assert np.array_equal(observed[inside], plain[inside])
    assert np.array_equal(env._observation()[0], observed)


def test_wall_projection_replaces_a_push_into_a_wall_by_a_clear_one_and_reports_it() -> None:
    from mssearch.policies.learned.observations import clear_push_from_action
    from mssearch.rl.push.env import WallProjection

    projected = WallProjection(make_push_env(experiment_for(["command=train_push"])))
    env = projected.unwrapped
    try:
        projected.reset(seed=5)
        env.world.arrange([(KINDS["tomato_soup_can"], [0.64, 0.19, 0.08], _yaw(0.0))])  # the bin's +x/+y corner
        env.ooi = env.world.target
        env._update(env._observe())

        def clear(action: np.ndarray) -> bool:
            return clear_push_from_action(env._scene, env._centre, action, 0.32, env.fsp.distance) is not None

        actions = [  # crop-edge starts pushing outwards, and the same start pushing inwards
            np.array([math.cos(a), math.sin(a), math.sin(a), math.cos(a), 0.0, 1.0], np.float32)
            for a in np.linspace(-math.pi, math.pi, 8, endpoint=False)
        ]
        blocked = next(action for action in actions if not clear(action))
        free = np.zeros(6, np.float32)
        free[3] = free[5] = 1.0
        assert clear(free) and np.array_equal(projected.project(free), free)
        replaced = projected.project(blocked)
        assert clear(replaced) and not np.array_equal(replaced, blocked)
        assert np.all(np.abs(replaced) <= 1.0)
        _, _, _, _, info = projected.step(blocked)
        assert clear(info["executed_action"]) and info["reason"] != "bin_collision"
    finally:
        projected.close()


def test_wall_projection_is_seeded_by_reset() -> None:
    from mssearch.rl.push.env import WallProjection

    projected = WallProjection(make_push_env(experiment_for(["command=train_push"])))
    try:
        runs = []
        for _ in range(2):
            projected.reset(seed=11)
            actions = np.random.default_rng(3).uniform(-1, 1, (3, 6)).astype(np.float32)
            runs.append([projected.step(action)[4]["executed_action"] for action in actions])
        assert all(np.array_equal(a, b) for a, b in zip(*runs))
    finally:
        projected.close()


def test_the_near_baseline_starts_its_clear_pushes_near_the_ooi(env: PushEnv) -> None:
    from mssearch.policies.learned.observations import clear_push_from_action
    from mssearch.rl.push.evaluation import NEAR_RADIUS, NEAR_TRIES, random_feasible

    env.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(10):
        action = random_feasible(env, rng, NEAR_TRIES, NEAR_RADIUS)
        assert math.hypot(action[0], action[1]) < NEAR_RADIUS
        assert clear_push_from_action(env._scene, env._centre, action, env.world.config.transit_height, 0.1) is not None


@pytest.fixture(scope="module")
def gain_env():
    """The push env with the layer below's term (push_env.grasp_gain) and the shipped grasp network."""
    built = make_push_env(experiment_for(["command=train_push", "push_env.grasp_gain=2"]))
    yield built
    built.close()


def _scripted(env: PushEnv, items: list) -> float:
    """Arrange ``items`` (the first is the OOI) as an episode's scene, its grasp value computed as reset does."""
    env.world.arrange(items)
    env.ooi = env.world.target
    env._update(env._observe())
    env.value, env.pushes = env._grasp_value(env._scene), 0
    return env.value


def _push_body(env: PushEnv, body: int, direction: float, back: float = 0.09) -> tuple[float, dict]:
    heading = np.array([math.cos(direction), math.sin(direction), 0.0])
    start = env.world.pose(body)[0] - back * heading
    start[2] = env.world.bin.floor_top + 0.03
    _, reward, _, _, info = env.step_push(start, direction, direction + math.pi / 2)
    assert info["executed"]
    return reward, info


def test_grasp_gain_pays_a_push_that_frees_a_boxed_in_target(gain_env: PushEnv) -> None:
    """A can boxed in by four standing sugar boxes: the network's best grasp is poor (P < 0.6); sliding one box
    off along its length frees the can (P > 0.9). The reward is Eq. 1 plus grasp_gain times that gain."""
    sugar, can = KINDS["sugar_box"], KINDS["tomato_soup_can"]
    items = [
        (can, [0.5, 0.0, 0.08], _yaw(0.0)),
        (sugar, [0.5, 0.085, 0.08], _yaw(0.0)),
        (sugar, [0.5, -0.085, 0.08], _yaw(0.0)),
        (sugar, [0.585, 0.0, 0.08], _yaw(math.pi / 2)),
        (sugar, [0.415, 0.0, 0.08], _yaw(math.pi / 2)),
    ]
    before = _scripted(gain_env, items)
    assert 0.0 < before < 0.6
    reward, info = _push_body(gain_env, list(gain_env.world.objects)[3], -math.pi / 2)
    gain = info["grasp_value"] - before
    assert info["grasp_value"] > 0.9 and gain > 0.3
    assert reward == pytest.approx(info["eq1"] + 2.0 * gain)


def test_grasp_gain_adds_little_for_a_push_that_leaves_the_grasp_as_it_was(gain_env: PushEnv) -> None:
    """A graspable can pushed into a U of standing sugar boxes: Eq. 1 charges the lost free space, and the grasp
    value, as graspable after the push as before (the U is open behind it), adds next to nothing."""
    sugar, can = KINDS["sugar_box"], KINDS["tomato_soup_can"]
    items = [
        (can, [0.5, -0.01, 0.08], _yaw(0.0)),
        (sugar, [0.5, 0.135, 0.08], _yaw(0.0)),
        (sugar, [0.585, 0.05, 0.08], _yaw(math.pi / 2)),
        (sugar, [0.415, 0.05, 0.08], _yaw(math.pi / 2)),
    ]
    before = _scripted(gain_env, items)
    assert before > 0.9
    reward, info = _push_body(gain_env, gain_env.world.target, math.pi / 2, back=0.05)
    gain = info["grasp_value"] - before
    assert gain_env.world.pose(gain_env.world.target)[0][1] > 0.05  # it went into the U
    assert abs(gain) < 0.1 and info["eq1"] < -1.0
    assert reward == pytest.approx(info["eq1"] + 2.0 * gain)


def test_grasp_gain_off_plans_no_grasp(env: PushEnv) -> None:
    """With grasp_gain 0 (the default) the env has no grasp policy and the reward is Eq. 1's alone."""
    assert env.settings.grasp_gain == 0.0 and env.grasp is None
    env.reset(seed=5)
    _, reward, _, _, info = env.step(np.zeros(6, np.float32))
    assert info["grasp_value"] == 0.0 and (not info["executed"] or reward == info["eq1"])


def test_push_rewards_split_the_reward_into_its_two_terms(gain_env: PushEnv) -> None:
    """evaluation.push_rewards: per push, Eq. 1's term and the grasp value before and after, which add up to the
    reward of every executed push; each push's value before is the one after the push before it."""
    from mssearch.rl.push.evaluation import push_rewards

    rng = np.random.default_rng(0)
    result = push_rewards(gain_env, lambda e, o: rng.uniform(-1, 1, 6).astype(np.float32), 2)
    rewards, executed = np.asarray(result["reward"]), np.asarray(result["executed"])
    before, after, eq1 = (np.asarray(result[key]) for key in ("value_before", "value_after", "eq1"))
    assert len(rewards) == 10 and executed.any()
    assert np.allclose(rewards[executed], eq1[executed] + 2.0 * (after - before)[executed])
    assert np.all(after[~executed] == before[~executed])  # a refused push changes nothing
    assert np.array_equal(before[1:5], after[:4]) and np.array_equal(before[6:], after[5:9])

"""The push sub-POMDP of paper §IV-A as a Gymnasium environment, ``mssearch/Push-v0``.

Each episode builds a heap of ``push_env.heap`` objects from a seed, picks one visible object of interest (OOI)
and allows ``push_env.pushes`` pushes. Observation (:func:`push_observation`): the 40x40 crop of the height map
(heights above the bin floor in metres / ``height_scale``, clipped to [0, 1]) centred on the OOI, with everything
outside the bin's floor (walls, table, beyond the image) at 1, shape (1, 40, 40), float32. Action
(x_rel, y_rel, sin a, cos a, sin phi, cos phi) in [-1, 1]^6: the push start relative to the crop, the push
direction a and the gripper yaw phi (the fingers' closing axis), both as image-plane angles (u right, v down),
converted to world angles through the camera; the start is deprojected at the height found there (the closed
fingertips start just above it, and at least 1.4 cm above the floor). The push is 10 cm long.
Reward: paper Eq. 1 (weighted change of free space, centimetres); an infeasible push is not executed and costs
``infeasible_penalty``. The episode terminates when the OOI has left the bin and is truncated after the last
push. Scene seeds are drawn from the ``train`` split (``mssearch/seeds.py``), so training never sees a validation
or test heap; ``reset(options={"scene_seed": s})`` builds a chosen heap instead (evaluation).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from mssearch.perception.crops import OBSERVATION_SIZE, crop, crop_pixel, crop_size_for, mask_centre
from mssearch.perception.free_space import free_space, push_reward
from mssearch.perception.scene import SceneObservation, observe
from mssearch.policies.geometry import TIP_BELOW_TOOL, hand_clear_of_bin
from mssearch.rl.files import env_config
from mssearch.seeds import draw_train_seed
from mssearch.sim import primitives
from mssearch.sim.factory import make_world

# What Push-v0 observes; exported with a trained policy, so the plug-in feeds it what it was trained on.
OBSERVATION = "heights+walls"


def decode_action(action: np.ndarray) -> tuple[float, float, float, float]:
    """(x_rel, y_rel, image push angle, image yaw angle) of a raw action in [-1, 1]^6."""
    action = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    return float(action[0]), float(action[1]), math.atan2(action[2], action[3]), math.atan2(action[4], action[5])


def height_crop(scene: SceneObservation, centre: tuple[float, float], scale: float) -> np.ndarray:
    """The (1, 40, 40) observation: heights above the bin floor around ``centre``, scaled and clipped."""
    return _resized(_height_window(scene, centre, scale))


def push_observation(scene: SceneObservation, centre: tuple[float, float], scale: float) -> np.ndarray:
    """The push env's (1, 40, 40) observation: :func:`height_crop` with every pixel outside the bin's floor (the
    walls' slopes, the table, beyond the image) at 1, the top of the scale.

    Why: the walls decide whether a push can be executed (60% of uniform pushes meet one), but in the plain height
    crop a wall is a rim one cell wide with the table beyond it at 0, the value of empty floor; here the walls are
    obstacles the full height of the scale. (Policies trained before this observe ``height_crop``; the exported
    weights say which: ``OBSERVATIONS``.)
    """
    window = _height_window(scene, centre, scale)
    window[~crop(scene.bin_bottom, centre, window.shape[0], False)] = 1.0
    return _resized(window)


def _height_window(scene: SceneObservation, centre: tuple[float, float], scale: float) -> np.ndarray:
    """The full-resolution crop window of scaled heights (crop first: scaling the window is cheap)."""
    window = crop(scene.heights, centre, crop_size_for(scene.depth.shape[1]), scene.floor_height)
    return np.clip((window - scene.floor_height) / scale, 0.0, 1.0).astype(np.float32)


def _resized(window: np.ndarray) -> np.ndarray:
    """A crop window resized to the (1, 40, 40) observation (area averaging)."""
    import cv2

    small = cv2.resize(window, (OBSERVATION_SIZE, OBSERVATION_SIZE), interpolation=cv2.INTER_AREA)
    return small[None].astype(np.float32)


# Observation functions by the name a trained policy's export gives (exports without one observe "heights").
OBSERVATIONS = {"heights": height_crop, OBSERVATION: push_observation}


class PushEnv(gymnasium.Env):
    """See the module docstring. ``overrides`` are Hydra-style dotted keys of the root config."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, config: Any = None, render_mode: str | None = None, **overrides: Any) -> None:
        cfg = env_config(config, overrides)
        cfg.sim.camera.width, cfg.sim.camera.height = cfg.push_env.width, cfg.push_env.height
        self.cfg = cfg
        self.render_mode = render_mode
        self.world = make_world(cfg)
        self.observation_space = spaces.Box(0.0, 1.0, (1, OBSERVATION_SIZE, OBSERVATION_SIZE), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (6,), np.float32)
        self._rng = np.random.default_rng()
        self._scene: SceneObservation | None = None
        self._centre = (0.0, 0.0)
        self.ooi = -1
        self.pushes = 0

    # ----------------------------------------------------------------- gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        fixed = (options or {}).get("scene_seed")
        for attempt in range(10):
            scene_seed = int(fixed) + attempt if fixed is not None else draw_train_seed(self._rng)
            self.world.new_trial(scene_seed, self.cfg.push_env.heap)
            scene = self._observe()
            candidates = sorted(
                body for body, area in scene.perception.areas.items() if area >= self.cfg.perception.min_target_pixels
            )
            if candidates:
                break
        # In ten heaps without a visible object (never seen), fall back to any object of the last heap.
        self.ooi = int(self._rng.choice(candidates or sorted(self.world.objects)))
        self.pushes = 0
        self._update(scene)
        return self._observation(), {"scene_seed": scene_seed, "ooi": self.world.objects[self.ooi]}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        assert self._scene is not None, "call reset() first"
        start, direction, yaw = push_from_action(self._scene, self._centre, action, self.cfg.sim.transit_height)
        return self.step_push(start, direction, yaw)

    def step_push(
        self, start: np.ndarray | None, direction: float = 0.0, yaw: float = 0.0
    ) -> tuple[np.ndarray, float, bool, bool, dict]:
        """A step with a push given in the world (m, rad), e.g. planned by the FSP; ``start=None`` is a push
        that could not be planned and is scored like an infeasible one."""
        assert self._scene is not None, "call reset() first"
        before = self._free_space(self._scene)
        if start is None:
            outcome = primitives.Outcome("push", False, "no_plan")
        else:
            outcome = primitives.push(self.world, start, direction, yaw, self.cfg.fsp.distance)
        self.pushes += 1
        if outcome.executed:
            scene = self._observe()
            self._update(scene)
            after = self._free_space(scene)
            reward = push_reward(before, after, self.ooi) if self.ooi in before and self.ooi in after else 0.0
        else:
            reward = self.cfg.push_env.infeasible_penalty
        terminated = not self.world.in_bin(self.ooi)
        truncated = self.pushes >= self.cfg.push_env.pushes and not terminated
        info = {"executed": outcome.executed, "reason": outcome.reason, "bin_collision": outcome.bin_collision}
        return self._observation(), float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        return self.world.render().rgb if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.close()

    def clears_walls(self, action: np.ndarray) -> bool:
        """Whether ``action``'s push, in the current scene, keeps the hand and fingers clear of the bin walls
        (``clear_push_from_action``, the check of the wall projection, the plug-in and the baselines)."""
        assert self._scene is not None, "call reset() first"
        scene, cfg = self._scene, self.cfg
        return clear_push_from_action(scene, self._centre, action, cfg.sim.transit_height, cfg.fsp.distance) is not None

    # ----------------------------------------------------------------- helpers
    def _observe(self) -> SceneObservation:
        return observe(self.world, self.world.render(), min_target_pixels=1)

    def _update(self, scene: SceneObservation) -> None:
        """Keep the scene; re-centre on the OOI while it is visible (else keep the last centre)."""
        self._scene = scene
        mask = scene.masks.get(self.ooi)
        if mask is not None and mask.any():
            self._centre = mask_centre(mask)

    def _observation(self) -> np.ndarray:
        assert self._scene is not None
        return push_observation(self._scene, self._centre, self.cfg.push_env.height_scale)

    def _free_space(self, scene: SceneObservation) -> dict[int, float]:
        """FS (cm) of every visible object in the bin."""
        metres_per_pixel = scene.metres_per_pixel(scene.camera_height - scene.floor_height)
        return {
            body: 100.0 * value * metres_per_pixel for body, value in free_space(scene.masks, scene.bin_bottom).items()
        }


class WallProjection(gymnasium.Wrapper):
    """The push env with the bin-wall check in the loop (``train.wall_projection``): an action whose push would
    take the hand or the fingers through a wall (``clear_push_from_action``) is replaced by the first of its
    Gaussian perturbations, of growing scale (``SCALES``, ``per_scale`` draws each, clipped to [-1, 1]), that
    clears the check; with none clear the action goes through unchanged (and is refused and penalised by the env).
    ``info["executed_action"]`` is the action sent to the env, which the trainer stores in place of the policy's.

    Why: without it the critic has to learn from the crop alone which of the 6-d actions meet a wall (60% of
    uniform ones), and it did not: on three runs its Q values did not tell those pushes from free ones, and as the
    entropy weight fell the actor settled on pushes into walls (docs/push_training/README.md). With the projection
    the critic learns the free-space reward of executed pushes, and the plug-in applies the same check at
    inference (``mssearch/policies/learned_push.py``). The draws are seeded by ``reset(seed=...)``.
    """

    SCALES = (0.05, 0.1, 0.2, 0.4, 0.8, 1.6)

    def __init__(self, env: gymnasium.Env, per_scale: int = 4) -> None:
        super().__init__(env)
        self.per_scale = per_scale
        self._rng = np.random.default_rng(0)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        observation, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng([seed, 1])
        info["executed_action"] = np.zeros(self.action_space.shape, np.float32)
        return observation, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        executed = self.project(np.asarray(action, dtype=np.float32))
        observation, reward, terminated, truncated, info = self.env.step(executed)
        info["executed_action"] = executed
        return observation, reward, terminated, truncated, info

    def project(self, action: np.ndarray) -> np.ndarray:
        """``action`` when its push clears the walls, else the first clear perturbation (see the class)."""
        env: PushEnv = self.env.unwrapped  # type: ignore[assignment]
        action = np.clip(action, -1.0, 1.0).astype(np.float32)
        offsets = (
            scale * self._rng.standard_normal(action.shape) for scale in self.SCALES for _ in range(self.per_scale)
        )
        projected = project_action(action, env.clears_walls, offsets)
        return action if projected is None else projected


def projection_offsets(per_scale: int = 4, seed: int = 0) -> np.ndarray:
    """A fixed set of the projection's perturbations, (len(SCALES) * per_scale, 6), smallest scale first: what the
    plug-in uses, so that the same observation gives the same push."""
    rng = np.random.default_rng(seed)
    return np.concatenate([scale * rng.standard_normal((per_scale, 6)) for scale in WallProjection.SCALES])


def project_action(
    action: np.ndarray, clear: Callable[[np.ndarray], bool], offsets: Iterable[np.ndarray]
) -> np.ndarray | None:
    """``action`` when ``clear(action)``, else the first ``action + offset`` (clipped to [-1, 1]) that is clear,
    else None."""
    action = np.clip(action, -1.0, 1.0).astype(np.float32)
    if clear(action):
        return action
    for offset in offsets:
        candidate = np.clip(action + offset, -1.0, 1.0).astype(np.float32)
        if clear(candidate):
            return candidate
    return None


def push_from_action(
    scene: SceneObservation, centre: tuple[float, float], action: np.ndarray, transit_height: float
) -> tuple[np.ndarray, float, float]:
    """World push start (m), direction and yaw (rad) of ``action`` for the OOI crop centred on ``centre``."""
    x_rel, y_rel, push_angle, yaw_angle = decode_action(action)
    u, v = crop_pixel((x_rel, y_rel), centre, crop_size_for(scene.depth.shape[1]))
    rows, cols = scene.heights.shape
    inside = 0 <= round(v) < rows and 0 <= round(u) < cols
    surface = float(scene.heights[int(round(v)), int(round(u))]) if inside else scene.floor_height
    tool = min(max(scene.floor_height + 0.025, surface + TIP_BELOW_TOOL + 0.003), transit_height - 0.05)
    depth = scene.camera_height - tool
    start = scene.world_point(u, v, depth)
    direction = _world_angle(scene, start, u, v, depth, push_angle)
    yaw = _world_angle(scene, start, u, v, depth, yaw_angle)
    start[2] = tool
    return start, direction, yaw


def clear_push_from_action(
    scene: SceneObservation, centre: tuple[float, float], action: np.ndarray, transit_height: float, distance: float
) -> tuple[np.ndarray, float, float] | None:
    """:func:`push_from_action`, or None when its ``distance`` m push would take the hand or the fingers through
    a bin wall (``hand_clear_of_bin``)."""
    start, direction, yaw = push_from_action(scene, centre, action, transit_height)
    end = start[:2] + distance * np.array([math.cos(direction), math.sin(direction)])
    return (start, direction, yaw) if hand_clear_of_bin(scene, (start[:2], end), yaw, float(start[2])) else None


def push_pixels(
    scene: SceneObservation, centre: tuple[float, float], action: np.ndarray, tool_height: float, distance: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Image pixels (u, v) where ``action``'s push starts and ends (for drawing): at the tool's depth a pinhole
    camera maps image lengths to world lengths linearly, so the end is ``distance`` / (m per pixel) along the
    push's image angle; no deprojection round trip."""
    x_rel, y_rel, push_angle, _ = decode_action(action)
    u, v = crop_pixel((x_rel, y_rel), centre, crop_size_for(scene.depth.shape[1]))
    travel = distance / scene.metres_per_pixel(scene.camera_height - tool_height)
    return (float(u), float(v)), (float(u + travel * math.cos(push_angle)), float(v + travel * math.sin(push_angle)))


def _world_angle(
    scene: SceneObservation, here: np.ndarray, u: float, v: float, depth: float, image_angle: float
) -> float:
    """World angle (rad) of the image-plane direction ``image_angle`` at pixel (u, v), world point ``here``."""
    there = scene.world_point(u + 10.0 * math.cos(image_angle), v + 10.0 * math.sin(image_angle), depth)
    return math.atan2(there[1] - here[1], there[0] - here[0])

"""The push sub-POMDP of paper §IV-A as a Gymnasium environment, ``mssearch/Push-v0``.

Each episode builds a heap of ``push_env.heap`` objects from a seed, picks one visible object of interest (OOI)
and allows ``push_env.pushes`` pushes. Observation (:func:`push_observation`): the 40x40 crop of the height map
(heights above the bin floor in metres / ``HEIGHT_SCALE``, clipped to [0, 1]) centred on the OOI, with everything
outside the bin's floor (walls, table, beyond the image) at 1, shape (1, 40, 40), float32. Action
(x_rel, y_rel, sin a, cos a, sin phi, cos phi) in [-1, 1]^6: the push start relative to the crop, the push
direction a and the gripper yaw phi (the fingers' closing axis), both as image-plane angles (u right, v down),
converted to world angles through the camera; the start is deprojected at the height found there (the closed
fingertips start just above it, and at least 1.4 cm above the floor). The push is 10 cm long.
Reward: paper Eq. 1 (weighted change of free space, centimetres); an infeasible push is not executed and costs
``infeasible_penalty``. With ``push_env.grasp_gain`` = w > 0 the layer below's value joins it, as the paper's
hierarchy builds each layer's reward on the values of the layer below (§III): r = Eq. 1 + w (V' - V), where V is
the OOI's grasp value before the push and V' after it (:func:`grasp_value`: the quality, for the learned grasp a
calibrated P(lift), of the best grasp of the OOI that the grasp policy of the setup offers and the primitive would
execute; 0 where there is none or the OOI is not seen). A push that stands a flat box up or frees it from a wall
earns what it adds to the chance of lifting it, which free space alone does not pay for. ``info`` holds both
terms (``eq1``, ``grasp_value``). The episode terminates when the OOI has left the bin and is truncated after the last
push. Scene seeds are drawn from the ``train`` split (``mssearch/seeds.py``), so training never sees a validation
or test heap; ``reset(options={"scene_seed": s})`` builds a chosen heap instead (evaluation).

The env receives its own settings (``PushEnvConfig``), its world and the push geometry (``FspConfig``: the push
length); :func:`make_push_env` builds them from an experiment spec (in a training worker too) and is what
``gymnasium.make("mssearch/Push-v0", spec=...)`` calls.
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium
import numpy as np
from gymnasium import spaces

from mssearch.config import FspConfig, PushEnvConfig
from mssearch.perception.crops import OBSERVATION_SIZE, mask_centre
from mssearch.perception.free_space import free_space, push_reward
from mssearch.perception.scene import SceneObservation, observe
from mssearch.policies.hierarchy import GraspPolicy
from mssearch.policies.learned.observations import (
    PROJECTION_SCALES,
    clear_push_from_action,
    project_action,
    push_from_action,
    push_observation,
)
from mssearch.policies.setups import make_component
from mssearch.seeds import draw_train_seed
from mssearch.sim import primitives
from mssearch.sim.factory import make_world
from mssearch.sim.world import World
from mssearch.spec import Experiment, WorldSpec


def grasp_value(grasp: GraspPolicy, scene: SceneObservation, ooi: int) -> float:
    """V(s) of the OOI for the push reward (module docstring): the quality of ``grasp``'s plan of ``ooi`` when the
    grasp primitive would execute it (``scene.reach``, its kinematic pre-check, where the scene has one), else 0;
    0 too where the OOI is not visible or no grasp is planned."""
    if ooi not in scene.masks or not scene.masks[ooi].any():
        return 0.0
    plan = grasp.plan(scene, ooi)
    if plan is None:
        return 0.0
    if scene.reach is not None and scene.reach(plan.centre, plan.axis_angle, plan.width, plan.depth, plan.tilt) != "ok":
        return 0.0
    return float(plan.quality)


class PushEnv(gymnasium.Env):
    """See the module docstring. ``world`` renders at ``env.width`` x ``env.height`` (:func:`make_push_env`);
    the OOI is drawn among the objects with at least ``min_target_pixels`` visible. ``grasp``: the grasp policy of
    the reward's grasp value (needed when ``env.grasp_gain`` is not 0)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(
        self,
        env: PushEnvConfig,
        world: World,
        fsp: FspConfig,
        min_target_pixels: int,
        render_mode: str | None = None,
        grasp: GraspPolicy | None = None,
    ) -> None:
        if env.grasp_gain != 0.0 and grasp is None:
            raise ValueError(f"push_env.grasp_gain={env.grasp_gain} needs a grasp policy for the grasp value")
        self.settings, self.world, self.fsp, self.grasp = env, world, fsp, grasp
        self.value = 0.0  # the OOI's grasp value in the current scene (0 while grasp_gain is 0)
        self.min_target_pixels = min_target_pixels
        self.render_mode = render_mode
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
            self.world.new_trial(scene_seed, self.settings.heap)
            scene = self._observe()
            candidates = sorted(body for body, area in scene.perception.areas.items() if area >= self.min_target_pixels)
            if candidates:
                break
        # In ten heaps without a visible object (never seen), fall back to any object of the last heap.
        self.ooi = int(self._rng.choice(candidates or sorted(self.world.objects)))
        self.pushes = 0
        self._update(scene)
        self.value = self._grasp_value(scene)
        info = {"scene_seed": scene_seed, "ooi": self.world.objects[self.ooi], "grasp_value": self.value}
        return self._observation(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        assert self._scene is not None, "call reset() first"
        start, direction, yaw = push_from_action(self._scene, self._centre, action, self.world.config.transit_height)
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
            outcome = primitives.push(self.world, start, direction, yaw, self.fsp.distance)
        self.pushes += 1
        eq1 = gain = 0.0
        if outcome.executed:
            scene = self._observe()
            self._update(scene)
            after = self._free_space(scene)
            eq1 = push_reward(before, after, self.ooi) if self.ooi in before and self.ooi in after else 0.0
            value = self._grasp_value(scene)
            gain, self.value = value - self.value, value
            reward = eq1 + self.settings.grasp_gain * gain
        else:
            reward = self.settings.infeasible_penalty
        terminated = not self.world.in_bin(self.ooi)
        truncated = self.pushes >= self.settings.pushes and not terminated
        info = {
            "executed": outcome.executed,
            "reason": outcome.reason,
            "bin_collision": outcome.bin_collision,
            "eq1": eq1,
            "grasp_value": self.value,
        }
        return self._observation(), float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        return self.world.render().rgb if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.world.close()

    def clears_walls(self, action: np.ndarray) -> bool:
        """Whether ``action``'s push, in the current scene, keeps the hand and fingers clear of the bin walls
        (``clear_push_from_action``, the check of the wall projection, the plug-in and the baselines)."""
        assert self._scene is not None, "call reset() first"
        transit = self.world.config.transit_height
        return clear_push_from_action(self._scene, self._centre, action, transit, self.fsp.distance) is not None

    # ----------------------------------------------------------------- helpers
    def _observe(self) -> SceneObservation:
        return observe(self.world, self.world.render(), min_target_pixels=1)

    def _update(self, scene: SceneObservation) -> None:
        """Keep the scene; re-centre on the OOI while it is visible (else keep the last centre)."""
        self._scene = scene
        mask = scene.masks.get(self.ooi)
        if mask is not None and mask.any():
            self._centre = mask_centre(mask)

    def _grasp_value(self, scene: SceneObservation) -> float:
        """:func:`grasp_value` of the OOI in ``scene`` where the reward uses it (0 while ``grasp_gain`` is 0, and no
        planning is spent on it)."""
        if self.settings.grasp_gain == 0.0 or self.grasp is None:
            return 0.0
        return grasp_value(self.grasp, scene, self.ooi)

    def _observation(self) -> np.ndarray:
        assert self._scene is not None
        return push_observation(self._scene, self._centre)

    def _free_space(self, scene: SceneObservation) -> dict[int, float]:
        """FS (cm) of every visible object in the bin."""
        metres_per_pixel = scene.metres_per_pixel(scene.camera_height - scene.floor_height)
        return {
            body: 100.0 * value * metres_per_pixel for body, value in free_space(scene.masks, scene.bin_bottom).items()
        }


class WallProjection(gymnasium.Wrapper):
    """The push env with the bin-wall check in the loop (``sac.wall_projection``): an action whose push would
    take the hand or the fingers through a wall (``clear_push_from_action``) is replaced by the first of its
    Gaussian perturbations, of growing scale (``PROJECTION_SCALES``, ``per_scale`` draws each, clipped to [-1, 1]),
    that clears the check; with none clear the action goes through unchanged (and is refused and penalised by the
    env). ``info["executed_action"]`` is the action sent to the env, which the trainer stores in place of the
    policy's. The critic then learns the free-space reward of executed pushes, not which of the 6-d actions meet a
    wall, and the plug-in applies the same check at inference (``docs/training.md`` says why). The draws are seeded
    by ``reset(seed=...)``.
    """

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
            scale * self._rng.standard_normal(action.shape)
            for scale in PROJECTION_SCALES
            for _ in range(self.per_scale)
        )
        projected = project_action(action, env.clears_walls, offsets)
        return action if projected is None else projected


def make_push_env(spec: Experiment | None = None, render_mode: str | None = None) -> PushEnv:
    """The push env of an experiment (none: every default, as ``gymnasium.make("mssearch/Push-v0")`` builds it):
    ``spec.push_env`` (the schema's defaults where the command has none), the setup's push geometry (``fsp``), its
    own world rendering at ``push_env.width`` x ``push_env.height``, and with ``push_env.grasp_gain`` the setup's
    grasp policy (by default the shipped grasp network; its crops are metric, so it plans at the env's resolution
    too)."""
    settings = spec.push_env if spec is not None and spec.push_env is not None else PushEnvConfig()
    world = spec.world if spec is not None else WorldSpec()
    push = spec.setup.section("fsp") if spec is not None else FspConfig()
    world = replace(world, cell=world.cell.with_camera(settings.width, settings.height))
    grasp = make_component(spec.setup.grasp) if spec is not None and settings.grasp_gain != 0.0 else None
    return PushEnv(settings, make_world(world), push, world.min_target_pixels, render_mode, grasp)

"""The learned push policy as a plug-in of the hierarchy (setups 2 and 4, paper §IV).

Loads an exported ``push_policy.pt`` (inference weights of ``mssearch train push``) and runs it in plain torch:
the OOI's 40x40 height crop -> encoder -> the actor's deterministic action tanh(loc) -> a push. Quality: the
critic's value of that action squashed by a logistic, ``q = 1 / (1 + exp(-Q))``; Q is in the reward's units
(centimetres of free space, paper Eq. 1), so 0.5 means no expected gain, as for the FSP. The push is infeasible
(None, quality -1) when the hand would meet a bin wall on its path.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from mssearch.config import ConfigError
from mssearch.perception.crops import mask_centre
from mssearch.perception.scene import SceneObservation
from mssearch.policies.fsp import PlannedPush
from mssearch.policies.geometry import hand_clear_of_bin
from mssearch.rl.files import load_file
from mssearch.rl.networks import ActorHead, CriticHead, Encoder
from mssearch.rl.push_env import height_crop, push_from_action

POLICY_KIND = "mssearch-push-policy"


def load_push_policy(path: str | Path) -> dict:
    """The exported weights; a missing, corrupt or wrong-kind file is a one-line ConfigError naming it."""
    return load_file(path, "push.checkpoint", POLICY_KIND, "a push_policy.pt written by 'mssearch train push'")


class LearnedPushPolicy:
    """See the module docstring."""

    def __init__(self, path: str | Path, height_scale: float, distance: float, transit_height: float) -> None:
        payload = load_push_policy(path)
        self.encoder, self.actor, self.critic = Encoder(1), ActorHead(), CriticHead()
        try:
            self.encoder.load_state_dict(payload["encoder"])
            self.actor.load_state_dict(payload["actor"])
            self.critic.load_state_dict(payload["critic"])
        except (KeyError, RuntimeError) as error:
            raise ConfigError(
                f"push.checkpoint={path} does not match the push networks ({str(error).splitlines()[0]})"
            ) from None
        for module in (self.encoder, self.actor, self.critic):
            module.eval()
        self.height_scale, self.distance, self.transit_height = height_scale, distance, transit_height
        self.meta = payload.get("meta", {})

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> tuple[np.ndarray, float]:
        """Deterministic action and its Q value for one (1, 40, 40) observation."""
        feature = self.encoder(torch.from_numpy(observation)[None])
        loc, _ = self.actor(feature)
        action = torch.tanh(loc)
        return action[0].numpy(), float(self.critic(feature, action))

    def plan(self, scene: SceneObservation, ooi: int) -> PlannedPush | None:
        mask = scene.masks.get(ooi)
        if mask is None or not mask.any():
            return None
        centre = mask_centre(mask)
        action, value = self.act(height_crop(scene, centre, self.height_scale))
        start, direction, yaw = push_from_action(scene, centre, action, self.transit_height)
        end = start[:2] + self.distance * np.array([math.cos(direction), math.sin(direction)])
        if not hand_clear_of_bin(scene, (start[:2], end), yaw, float(start[2])):
            return None
        start_uv = _project(scene, start)
        end_uv = _project(scene, np.array([*end, start[2]]))
        return PlannedPush(
            start=(float(start[0]), float(start[1]), float(start[2])),
            direction=direction,
            yaw=yaw,
            distance=self.distance,
            quality=1.0 / (1.0 + math.exp(-value)),
            start_uv=start_uv,
            end_uv=end_uv,
        )


def _project(scene: SceneObservation, point: np.ndarray) -> tuple[float, float]:
    """Pixel (u, v) of a world point, by inverting the scene's deprojection on the z = point height plane."""
    depth = scene.camera_height - float(point[2])
    origin = scene.world_point(0.0, 0.0, depth)
    du = scene.world_point(1.0, 0.0, depth) - origin
    dv = scene.world_point(0.0, 1.0, depth) - origin
    matrix = np.array([du[:2], dv[:2]]).T
    u, v = np.linalg.solve(matrix, np.asarray(point[:2]) - origin[:2])
    return float(u), float(v)

"""The learned push policy as a plug-in of the hierarchy (setups 2 and 4, paper §IV).

Loads an exported ``push_policy.pt`` (inference weights of ``mssearch train push``) and runs it in plain torch:
the OOI's 40x40 crop (the observation the export names, ``observations.OBSERVATIONS``) -> encoder -> the actor's
deterministic action tanh(loc) -> a push. Quality: the critic's value of that action squashed by a logistic,
``q = 1 / (1 + exp(-Q))``; Q is in the reward's units (centimetres of free space, paper Eq. 1), so 0.5 means no
expected gain, as for the FSP. The networks run in float64 and their actions and values are rounded to fixed
grids, so that the same observation gives the same push on every machine (``numerics.py``).

Feasibility: a push whose hand or fingers would meet a bin wall (``hand_clear_of_bin``, the check the FSP uses)
is not proposed. A policy trained with the wall projection (recorded in its export) has such a push replaced by
the first clear one of a fixed set of perturbations of it, as in training (``observations.project_action``), its
quality the critic's value of the push executed. With ``samples`` > 0 (0 in the hierarchy; the periodic
evaluation of training uses ``FALLBACK_SAMPLES``), a push that still meets a wall falls back to that many fixed
uniform draws from the action space, ranked by the critic; with none feasible the push is infeasible (None,
quality -1). The draws are drawn once (seed 0, relative to the OOI's crop), so the same observation gives the
same push.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import torch

from mssearch.config import ConfigError
from mssearch.perception.crops import mask_centre
from mssearch.perception.scene import SceneObservation
from mssearch.policies.fsp import PlannedPush
from mssearch.policies.learned.checkpoints import PUSH_KIND, load_file
from mssearch.policies.learned.networks import ActorHead, CriticHead, Encoder
from mssearch.policies.learned.numerics import ACTION_GRID, NETWORK_DTYPE, PUSH_VALUE_GRID, logistic_quality, on_grid
from mssearch.policies.learned.observations import (
    OBSERVATIONS,
    clear_push_from_action,
    project_action,
    projection_offsets,
    push_pixels,
)

FALLBACK_SAMPLES = 16  # the wall fallback's draws where training and scripts/push_reward.py measure it


def load_push_policy(path: str | Path) -> dict:
    """The exported weights; a missing, corrupt or wrong-kind file is a one-line ConfigError naming it."""
    return load_file(path, "push.checkpoint", PUSH_KIND, "a push_policy.pt written by 'mssearch train push'")


def trained_with_projection(payload: dict) -> bool:
    """Whether an exported push policy was trained with the wall projection (exports before the ``sac`` section
    name it under ``train`` in their config)."""
    if "wall_projection" in payload:
        return bool(payload["wall_projection"])
    return bool(payload.get("meta", {}).get("config", {}).get("train", {}).get("wall_projection", False))


class _Candidates(torch.nn.Module):
    """Encoder -> actor's tanh(loc), then the critic's values of it and of the given draws, in one forward."""

    def __init__(self, encoder: Encoder, actor: ActorHead, critic: CriticHead) -> None:
        super().__init__()
        self.encoder, self.actor, self.critic = encoder, actor, critic

    def forward(self, image: torch.Tensor, draws: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        feature = self.encoder(image)
        loc, _ = self.actor(feature)
        actions = torch.cat([torch.tanh(loc), draws])
        return actions, self.critic(feature.expand(actions.shape[0], -1), actions)[:, 0]


class LearnedPushPolicy:
    """See the module docstring."""

    def __init__(self, path: str | Path, distance: float, transit_height: float, samples: int = 0) -> None:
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
            module.to(NETWORK_DTYPE).eval()
        observation = payload.get("observation", "heights")
        if observation not in OBSERVATIONS:
            raise ConfigError(
                f"push.checkpoint={path} observes {observation!r}; this version knows {sorted(OBSERVATIONS)}"
            )
        self.observe = OBSERVATIONS[observation]
        self.distance, self.transit_height = distance, transit_height
        if samples < 0:
            raise ValueError(f"samples={samples} is negative; valid: 0 (no fallback) or more")
        self.samples = int(samples)
        # A generator seeded afresh would draw these same actions on every call: draw them once.
        draws = torch.rand((self.samples, 6), generator=torch.Generator().manual_seed(0)) * 2 - 1
        self.draws = draws.to(NETWORK_DTYPE)
        self.meta = payload.get("meta", {})
        # A policy trained with the wall projection had its pushes into a wall replaced by the first clear
        # perturbation: its actions mean that, so here they get the same (with fixed draws).
        self.offsets = projection_offsets() if trained_with_projection(payload) else None
        # Traced once: the same arithmetic as the modules (tests compare them), faster than eager dispatch over ~20
        # small modules at batch 1 (docs/design.md). The trace keeps the draws' count dynamic.
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            example = (torch.zeros((1, 1, 40, 40), dtype=NETWORK_DTYPE), torch.zeros((2, 6), dtype=NETWORK_DTYPE))
            self.forward = torch.jit.trace(_Candidates(self.encoder, self.actor, self.critic).eval(), example)

    def observation(self, scene: SceneObservation, centre: tuple[float, float]) -> np.ndarray:
        """The (1, 40, 40) crop around ``centre`` that this policy was trained to observe."""
        return self.observe(scene, centre)

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> tuple[np.ndarray, float]:
        """Deterministic action and its Q value for one (1, 40, 40) observation."""
        actions, values = self.candidates(observation, 0)
        return actions[0], float(values[0])

    @torch.no_grad()
    def candidates(self, observation: np.ndarray, samples: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The deterministic action tanh(loc) first, then the first ``samples`` (at most ``self.samples``, the
        default) of the fixed uniform draws from [-1, 1]^6, and their Q values: arrays (1 + samples, 6) and
        (1 + samples,), on their grids."""
        samples = self.samples if samples is None else samples
        actions, values = self.forward(self._image(observation), self.draws[:samples])
        return on_grid(actions.numpy(), ACTION_GRID), on_grid(values.numpy(), PUSH_VALUE_GRID)

    @torch.no_grad()
    def values(self, observation: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The critic's Q of each of ``actions`` (N, 6) for one (1, 40, 40) observation: (N,), on its grid."""
        values = self.forward(self._image(observation), torch.from_numpy(actions).to(NETWORK_DTYPE))[1]
        return on_grid(values.numpy()[1:], PUSH_VALUE_GRID)

    @staticmethod
    def _image(observation: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(observation)[None].to(NETWORK_DTYPE)

    def plan(self, scene: SceneObservation, ooi: int) -> PlannedPush | None:
        mask = scene.masks.get(ooi)
        if mask is None or not mask.any():
            return None
        centre = mask_centre(mask)
        observation = self.observation(scene, centre)
        actions, values = self.candidates(observation)

        def clear(action: np.ndarray) -> bool:
            return clear_push_from_action(scene, centre, action, self.transit_height, self.distance) is not None

        if self.offsets is not None and not clear(actions[0]):
            projected = project_action(actions[0], clear, self.offsets)
            if projected is not None:
                actions[0], values[0] = projected, float(self.values(observation, projected[None])[0])
        # The deterministic push, then the samples best first (a stable sort keeps ties in draw order).
        for index in [0, *(1 + np.argsort(-values[1:], kind="stable"))]:
            push = clear_push_from_action(scene, centre, actions[index], self.transit_height, self.distance)
            if push is not None:
                start, direction, yaw = push
                start_uv, end_uv = push_pixels(scene, centre, actions[index], float(start[2]), self.distance)
                return PlannedPush(
                    start=(float(start[0]), float(start[1]), float(start[2])),
                    direction=direction,
                    yaw=yaw,
                    distance=self.distance,
                    quality=logistic_quality(values[index]),
                    start_uv=start_uv,
                    end_uv=end_uv,
                )
        return None

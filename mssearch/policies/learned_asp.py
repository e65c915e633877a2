"""The learned action selection policy (DQN, paper §V) as a plug-in of the hierarchy (setups 3 and 4).

Loads an exported ``asp_policy.pt`` (``mssearch train asp``) and picks the action with the highest Q value for
the observation of paper §V-A; an infeasible choice becomes skip in the hierarchy, as in training.
"""

from __future__ import annotations

from pathlib import Path

import torch

from mssearch.config import ConfigError
from mssearch.perception.scene import SceneObservation
from mssearch.policies.hierarchy import ACTIONS
from mssearch.rl.asp_env import asp_observation
from mssearch.rl.files import load_file
from mssearch.rl.networks import QNetwork

POLICY_KIND = "mssearch-asp-policy"


def load_asp_policy(path: str | Path) -> dict:
    """The exported Q-network; a missing, corrupt or wrong-kind file is a one-line ConfigError naming it."""
    return load_file(path, "asp.checkpoint", POLICY_KIND, "an asp_policy.pt written by 'mssearch train asp'")


class LearnedAsp:
    """Greedy action of the trained Q-network."""

    def __init__(self, path: str | Path, height_scale: float) -> None:
        payload = load_asp_policy(path)
        self.network = QNetwork()
        try:
            self.network.load_state_dict(payload["network"])
        except (KeyError, RuntimeError) as error:
            raise ConfigError(
                f"asp.checkpoint={path} does not match the Q-network ({str(error).splitlines()[0]})"
            ) from None
        self.network.eval()
        self.height_scale = height_scale

    @torch.no_grad()
    def values(self, scene: SceneObservation, ooi: int, q_grasp: float, q_push: float) -> torch.Tensor:
        observation = asp_observation(scene, ooi, q_grasp, q_push, self.height_scale)
        return self.network(
            torch.from_numpy(observation["image"])[None], torch.from_numpy(observation["scalars"])[None]
        )[0]

    def select(self, scene: SceneObservation, ooi: int, q_grasp: float, q_push: float) -> str:
        return ACTIONS[int(torch.argmax(self.values(scene, ooi, q_grasp, q_push)))]

"""The learned action selection policy (DQN, paper §V) as a plug-in of the hierarchy (setups 3 and 4).

Loads an exported ``asp_policy.pt`` (``mssearch train asp``) and picks the action with the highest Q value for
the observation of paper §V-A; an infeasible choice becomes skip in the hierarchy, as in training. The network
runs in float64 and its Q-values are rounded to a grid before the argmax (ties: the first action), so that the
same observation gives the same choice on every machine (``mssearch/policies/learned/numerics.py``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from mssearch.perception.scene import SceneObservation
from mssearch.policies.hierarchy import ACTIONS
from mssearch.policies.learned.checkpoints import ASP_KIND, load_file, load_network
from mssearch.policies.learned.networks import QNetwork
from mssearch.policies.learned.numerics import ASP_VALUE_GRID, NETWORK_DTYPE, on_grid
from mssearch.policies.learned.observations import asp_observation


def load_asp_policy(path: str | Path) -> dict:
    """The exported Q-network; a missing, corrupt or wrong-kind file is a one-line ConfigError naming it."""
    return load_file(path, "asp.checkpoint", ASP_KIND, "an asp_policy.pt written by 'mssearch train asp'")


class LearnedAsp:
    """Greedy action of the trained Q-network."""

    def __init__(self, path: str | Path) -> None:
        payload = load_asp_policy(path)
        self.network = QNetwork()
        load_network(self.network, payload.get("network"), "asp.checkpoint", path, "the Q-network")

    @torch.no_grad()
    def values(self, scene: SceneObservation, ooi: int, q_grasp: float, q_push: float) -> np.ndarray:
        """The Q-values of ``ACTIONS`` for ``ooi``, on their grid."""
        observation = asp_observation(scene, ooi, q_grasp, q_push)
        values = self.network(
            torch.from_numpy(observation["image"])[None].to(NETWORK_DTYPE),
            torch.from_numpy(observation["scalars"])[None].to(NETWORK_DTYPE),
        )[0]
        return on_grid(values.numpy(), ASP_VALUE_GRID)

    def select(self, scene: SceneObservation, ooi: int, q_grasp: float, q_push: float) -> str:
        """The action of the highest Q-value (the first of equal ones: ``np.argmax``)."""
        return ACTIONS[int(np.argmax(self.values(scene, ooi, q_grasp, q_push)))]

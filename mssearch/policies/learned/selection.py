"""The learned selection over all visible objects (setup 5, beyond the paper) as the scorer of
:class:`~mssearch.policies.hierarchy.PairSelectionPolicy`.

Loads an exported ``selection_policy.pt`` (``mssearch train selection``): a Q-network of the ASP's design (paper
Fig. 6) with two outputs, the value of grasping and of pushing an object, given the ASP's observation of that object
(paper §V-A: height and mask crops, x_rel, y_rel, q_grasp, q_push, is_target). Every visible object is scored in one
batch. As for the ASP, the network runs in float64 and its values are rounded to a grid, so that the same scene gives
the same choice on every machine (``mssearch/policies/learned/numerics.py``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from mssearch.perception.scene import SceneObservation
from mssearch.policies.hierarchy import PRIMITIVES, Decision
from mssearch.policies.learned.checkpoints import SELECTION_KIND, load_file, load_network
from mssearch.policies.learned.networks import QNetwork
from mssearch.policies.learned.numerics import ASP_VALUE_GRID, NETWORK_DTYPE, on_grid
from mssearch.policies.learned.observations import asp_observation

PAIR_ACTIONS = PRIMITIVES  # the network's outputs, in order: grasp, push


def load_selection_policy(path: str | Path) -> dict:
    """The exported Q-network; a missing, corrupt or wrong-kind file is a one-line ConfigError naming it."""
    return load_file(
        path, "selection.checkpoint", SELECTION_KIND, "a selection_policy.pt written by 'mssearch train selection'"
    )


def selection_network() -> QNetwork:
    """The pair Q-network: the ASP's network with one value per primitive."""
    return QNetwork(actions=len(PAIR_ACTIONS))


def observe_plans(scene: SceneObservation, plans: list[Decision]) -> tuple[np.ndarray, np.ndarray]:
    """The ASP observation of each planned object: images (N, 2, 40, 40) and scalars (N, 5), float32."""
    observations = [asp_observation(scene, plan.ooi, plan.q_grasp, plan.q_push) for plan in plans]
    images = np.stack([o["image"] for o in observations]) if observations else np.zeros((0, 2, 40, 40), np.float32)
    scalars = np.stack([o["scalars"] for o in observations]) if observations else np.zeros((0, 5), np.float32)
    return images, scalars


class LearnedSelection:
    """Q-values of (object, grasp | push) for every planned object of a scene, on their grid."""

    def __init__(self, path: str | Path) -> None:
        payload = load_selection_policy(path)
        self.network = selection_network()
        load_network(self.network, payload.get("network"), "selection.checkpoint", path, "the selection Q-network")

    @torch.no_grad()
    def values_of(self, images: np.ndarray, scalars: np.ndarray) -> np.ndarray:
        """(N, 2) values of observations already built."""
        values = self.network(
            torch.from_numpy(np.asarray(images)).to(NETWORK_DTYPE),
            torch.from_numpy(np.asarray(scalars)).to(NETWORK_DTYPE),
        )
        return on_grid(values.numpy(), ASP_VALUE_GRID)

    def values(self, scene: SceneObservation, plans: list[Decision]) -> np.ndarray:
        return self.values_of(*observe_plans(scene, plans))

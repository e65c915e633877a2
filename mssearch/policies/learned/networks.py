"""Networks of paper Fig. 5 (push policy) and Fig. 6 (action selection), in plain torch.

The CNN encoder maps a (C, 40, 40) image to a 98-d feature vector. The push policy's actor (a TanhNormal over
the 6-d action) and its twin Q critics read that feature; the encoder is shared by actor and critic and trained
jointly through the critic loss (the actor loss sees a detached feature; see ``mssearch/rl/push/sac.py``).
"""

from __future__ import annotations

import torch
from torch import nn

FEATURES = 98


class Encoder(nn.Module):
    """(..., C, 40, 40) -> (..., 98): three strided convolutions, a linear layer, LayerNorm and tanh."""

    def __init__(self, channels: int = 1, features: int = FEATURES) -> None:
        super().__init__()
        # 16-32-32 channels: the second convolution dominates an update's cost on the CPU.
        self.convolutions = nn.Sequential(
            nn.Conv2d(channels, 16, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        self.shape = (channels, 40, 40)
        with torch.no_grad():
            flat = self.convolutions(torch.zeros(1, channels, 40, 40)).shape[-1]
        self.head = nn.Sequential(nn.Linear(flat, features), nn.LayerNorm(features), nn.Tanh())

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """Any leading batch dims (none included): (..., C, 40, 40) -> (..., 98)."""
        leading = image.shape[:-3]
        features = self.head(self.convolutions(image.reshape(-1, *self.shape)))
        return features.reshape(*leading, -1)


def mlp(inputs: int, outputs: int, hidden: int = 256) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, outputs)
    )


class ActorHead(nn.Module):
    """feature (B, 98) -> (loc, scale) of a 6-d TanhNormal; scale = softplus + 0.01 (a floor on the scale bounds
    the log-probabilities that enter the soft Q target: with 1e-4 the critic loss diverged after ~3k steps)."""

    def __init__(self, actions: int = 6, features: int = FEATURES, hidden: int = 256) -> None:
        super().__init__()
        self.net = mlp(features, 2 * actions, hidden)

    def forward(self, feature: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc, raw_scale = self.net(feature).chunk(2, dim=-1)
        return loc, nn.functional.softplus(raw_scale) + 0.01


class CriticHead(nn.Module):
    """(feature (B, 98), action (B, 6)) -> Q (B, 1)."""

    def __init__(self, actions: int = 6, features: int = FEATURES, hidden: int = 256) -> None:
        super().__init__()
        self.net = mlp(features + actions, 1, hidden)

    def forward(self, feature: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([feature, action], dim=-1))


class QNetwork(nn.Module):
    """Paper Fig. 6: the push policy's encoder design on the (2, 40, 40) depth + OOI-mask image; its 98
    features concatenated with the scalars (x_rel, y_rel, q_grasp, q_push, is_target: see
    mssearch/rl/asp/env.py, whose ``SCALARS`` is the default ``scalars``); three action values."""

    def __init__(self, scalars: int = 5, actions: int = 3, hidden: int = 256) -> None:
        super().__init__()
        self.encoder = Encoder(2)
        self.head = mlp(FEATURES + scalars, actions, hidden)

    def forward(self, image: torch.Tensor, scalars: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.encoder(image), scalars], dim=-1))


class MaxPool2x2(nn.Module):
    """``nn.MaxPool2d(2)`` on even sizes, as the elementwise max of the four strided quarter grids: the same values
    (a max is exact, in any order) at a fifth to a seventh of the time. Written by hand because MaxPool2d's CPU kernel
    costs as much as the convolution before it at these sizes (35 crops of 16x32x32, one thread, torch 2.13: 3.7 ms
    against 0.55 ms in float64)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        top = torch.maximum(x[..., 0::2, 0::2], x[..., 0::2, 1::2])
        return torch.maximum(top, torch.maximum(x[..., 1::2, 0::2], x[..., 1::2, 1::2]))


class GraspQualityNetwork(nn.Module):
    """A GQ-CNN-style grasp-quality network (Dex-Net 2.0): the (2, 32, 32) crop centred on a grasp and turned to its
    closing axis (heights relative to the pads' centre, the OOI's mask; ``observations.grasp_crop``) through
    three convolutions, joined with the grasp's opening and pad depth (m) and, with ``grasp_inputs`` 4, its
    approach: the hand's tilt about and across the closing axis (rad, 0 for top-down); the logit of P(lift)."""

    def __init__(self, hidden: int = 128, grasp_inputs: int = 2) -> None:
        super().__init__()
        self.grasp_inputs = grasp_inputs
        self.convolutions = nn.Sequential(
            nn.Conv2d(2, 16, 5, padding=2),
            nn.ReLU(),
            MaxPool2x2(),
            nn.Conv2d(16, 32, 3, padding=1),
            nn.ReLU(),
            MaxPool2x2(),
            nn.Conv2d(32, 32, 3, padding=1),
            nn.ReLU(),
            MaxPool2x2(),
            nn.Flatten(),
        )
        self.head = nn.Sequential(nn.Linear(GRASP_FEATURES + grasp_inputs, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, crop: torch.Tensor, grasp: torch.Tensor) -> torch.Tensor:
        """crop (B, 2, 32, 32), grasp (B, 2) = (opening, pad depth) in m, or (B, 4) with the tilts in rad ->
        logits (B,)."""
        return self.logits(self.convolutions(crop), grasp)

    def logits(self, features: torch.Tensor, grasp: torch.Tensor) -> torch.Tensor:
        """The head on the convolutions' flat features (B, 512) and the grasp's inputs (B, 2 or 4) -> logits (B,)."""
        return self.head(torch.cat([features, grasp * 10.0], dim=-1))[:, 0]


GRASP_FEATURES = 32 * 4 * 4  # the grasp network's flat convolution features


def grasp_network_for(state: dict | None) -> GraspQualityNetwork:
    """An untrained :class:`GraspQualityNetwork` of the shape of the weights ``state`` (with the approach among its
    inputs or not); the plain one where ``state`` does not say (loading it then fails in one line)."""
    weight = (state or {}).get("head.0.weight") if isinstance(state, dict) else None
    inputs = int(weight.shape[1]) - GRASP_FEATURES if weight is not None and weight.ndim == 2 else 2
    return GraspQualityNetwork(grasp_inputs=inputs if inputs in (2, 4) else 2)

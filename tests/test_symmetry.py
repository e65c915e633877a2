"""The D4 replay augmentation of push training: the action moves with the image."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from mssearch.rl.common.symmetry import ELEMENTS, D4Augmentation, transform_actions, transform_images

SIZE = 40


def _pixel(relative: float) -> float:
    """Crop pixel (column or row) of a relative coordinate in [-1, 1], as push_env.crop_pixel maps it."""
    return (relative + 1.0) / 2.0 * (SIZE - 1)


def _marked(start: tuple[int, int], push: float, yaw: float, reach: int = 9) -> tuple[torch.Tensor, torch.Tensor]:
    """An image with a 1 at the push start (u, v), a 2 ``reach`` px along the push and a 3 along the yaw axis,
    and the action that starts there."""
    image = torch.zeros(1, 1, SIZE, SIZE)
    u, v = start
    image[0, 0, v, u] = 1.0
    image[0, 0, round(v + reach * math.sin(push)), round(u + reach * math.cos(push))] = 2.0
    image[0, 0, round(v + reach * math.sin(yaw)), round(u + reach * math.cos(yaw))] = 3.0
    relative = [2.0 * u / (SIZE - 1) - 1.0, 2.0 * v / (SIZE - 1) - 1.0]
    action = torch.tensor([[*relative, math.sin(push), math.cos(push), math.sin(yaw), math.cos(yaw)]])
    return image, action


@pytest.mark.parametrize("element", range(ELEMENTS))
def test_the_transformed_action_points_at_what_the_transformed_image_shows(element: int) -> None:
    image, action = _marked((11, 6), push=0.4, yaw=0.4 + math.pi / 2)
    g = torch.tensor([element])
    image, action = transform_images(image, g)[0, 0], transform_actions(action, g)[0]
    u, v = _pixel(float(action[0])), _pixel(float(action[1]))
    assert image[round(v), round(u)] == 1.0
    push, yaw = math.atan2(action[2], action[3]), math.atan2(action[4], action[5])
    assert image[round(v + 9 * math.sin(push)), round(u + 9 * math.cos(push))] == 2.0
    assert image[round(v + 9 * math.sin(yaw)), round(u + 9 * math.cos(yaw))] == 3.0


def test_the_eight_elements_are_distinct_and_the_first_is_the_identity() -> None:
    image, action = _marked((11, 6), push=0.4, yaw=1.3)
    images = transform_images(image.expand(ELEMENTS, -1, -1, -1), torch.arange(ELEMENTS))
    actions = transform_actions(action.expand(ELEMENTS, -1), torch.arange(ELEMENTS))
    assert torch.equal(images[0], image[0]) and torch.equal(actions[0], action[0])
    assert len({tuple(a.round(decimals=5).tolist()) for a in actions}) == ELEMENTS
    assert len({images[i].flatten().nonzero().flatten().tolist().__str__() for i in range(ELEMENTS)}) == ELEMENTS


def test_a_transition_is_transformed_as_one() -> None:
    """Observation, next observation and action of each sample get the same element; samples get different ones;
    rewards are left alone."""
    batch_size = 256
    image, action = _marked((11, 6), push=0.4, yaw=1.3)
    batch = TensorDict(
        {
            "observation": image.expand(batch_size, -1, -1, -1).clone(),
            "action": action.expand(batch_size, -1).clone(),
            ("next", "observation"): image.expand(batch_size, -1, -1, -1).clone(),
            ("next", "reward"): torch.arange(batch_size, dtype=torch.float32)[:, None],
        },
        batch_size=[batch_size],
    )
    out = D4Augmentation(torch.Generator().manual_seed(0))(batch)
    assert torch.equal(out.get("observation"), out.get(("next", "observation")))
    assert torch.equal(out.get(("next", "reward"))[:, 0], torch.arange(batch_size, dtype=torch.float32))
    for index in range(batch_size):
        u, v = _pixel(float(out["action"][index, 0])), _pixel(float(out["action"][index, 1]))
        assert out["observation"][index, 0, round(v), round(u)] == 1.0
    assert len({tuple(a.round(decimals=5).tolist()) for a in out["action"]}) == ELEMENTS


def test_a_mirrored_action_selection_sample_keeps_the_ooi_where_its_crop_says() -> None:
    """ASP samples: crops and (x_rel, y_rel) mirrored alike, in observation and next observation, the four mirrors
    all drawn, the discrete action, q_grasp, q_push and is_target untouched."""
    from mssearch.rl.common.symmetry import MIRRORS, MirrorAugmentation

    batch_size = 64
    image = torch.zeros(batch_size, 2, SIZE, SIZE)
    image[:, 0, 5, 30] = 1.0  # a mark up and right of the OOI: it moves with the OOI's image position
    scalars = torch.tensor([0.5, -0.25, 0.7, 0.3, 1.0]).expand(batch_size, -1)
    batch = TensorDict(
        {
            "image": image.clone(),
            "scalars": scalars.clone(),
            "action": torch.tensor([0, 1, 0]).expand(batch_size, -1).clone(),
            ("next", "image"): image.clone(),
            ("next", "scalars"): scalars.clone(),
        },
        batch_size=[batch_size],
    )
    out = MirrorAugmentation(torch.Generator().manual_seed(0))(batch)
    assert torch.equal(out["image"], out["next", "image"]) and torch.equal(out["scalars"], out["next", "scalars"])
    assert torch.equal(out["scalars"][:, 2:], scalars[:, 2:])
    assert torch.equal(out["action"], torch.tensor([0, 1, 0]).expand(batch_size, -1))
    for index in range(batch_size):
        x_rel, y_rel = out["scalars"][index, :2].tolist()
        v, u = (out["image"][index, 0] == 1.0).nonzero()[0].tolist()
        # right of the centre when x_rel keeps its sign, left when negated; likewise up/down with y_rel
        assert (u == 30) == (x_rel == 0.5) and (u == SIZE - 1 - 30) == (x_rel == -0.5)
        assert (v == 5) == (y_rel == -0.25) and (v == SIZE - 1 - 5) == (y_rel == 0.25)
    assert len({tuple(s.tolist()) for s in out["scalars"][:, :2]}) == MIRRORS

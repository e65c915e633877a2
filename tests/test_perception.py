"""Crops, coordinates, target identification and the free-space metric on synthetic images."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mssearch.perception.crops import (
    crop,
    crop_pixel,
    crop_size_for,
    depth_observation,
    mask_centre,
    mask_observation,
    relative_coordinates,
)
from mssearch.perception.free_space import bin_bottom_mask, free_space, free_space_of, push_reward
from mssearch.perception.masks import perceive
from mssearch.sim.world import World


def test_crop_size_scales_with_resolution() -> None:
    assert crop_size_for(640) == 220 and crop_size_for(320) == 110 and crop_size_for(1280) == 440


def test_crop_inside_the_image_is_the_window() -> None:
    image = np.arange(100, dtype=np.float32).reshape(10, 10)
    window = crop(image, (5.0, 4.0), 4, fill=-1.0)
    np.testing.assert_array_equal(window, image[2:6, 3:7])


def test_crop_at_the_border_is_padded_not_shifted() -> None:
    image = np.arange(100, dtype=np.float32).reshape(10, 10)
    window = crop(image, (0.0, 0.0), 4, fill=-1.0)
    # The window spans rows/cols -2..1: the top-left 2x2 is padding, the image's corner sits at the centre.
    np.testing.assert_array_equal(window[:2, :], -1.0)
    np.testing.assert_array_equal(window[:, :2], -1.0)
    np.testing.assert_array_equal(window[2:, 2:], image[:2, :2])
    far = crop(image, (40.0, 40.0), 4, fill=7.0)
    assert np.all(far == 7.0)


def test_observations_are_40x40_and_keep_the_object_centred() -> None:
    depth = np.full((480, 640), 0.6, dtype=np.float32)
    mask = np.zeros((480, 640), dtype=bool)
    mask[200:240, 300:340] = True
    depth[mask] = 0.5
    centre = mask_centre(mask)
    assert centre == (319.5, 219.5)
    size = crop_size_for(640)
    observed_depth = depth_observation(depth, centre, size, fill=0.6)
    observed_mask = mask_observation(mask, centre, size)
    assert observed_depth.shape == observed_mask.shape == (40, 40)
    assert observed_mask[18:22, 18:22].min() == pytest.approx(1.0)
    assert observed_mask[0, 0] == 0.0 and observed_depth[20, 20] == pytest.approx(0.5)
    # 40 px of 220 -> about 7.3 of 40 cells covered per side.
    assert observed_mask.sum() == pytest.approx(40 * 40 * (40 / 220) ** 2, rel=0.02)


def test_relative_coordinates_and_their_inverse() -> None:
    assert relative_coordinates((0.0, 0.0), 640, 480) == (-1.0, -1.0)
    assert relative_coordinates((639.0, 479.0), 640, 480) == (1.0, 1.0)
    x_rel, y_rel = relative_coordinates((319.5, 239.5), 640, 480)
    assert x_rel == pytest.approx(0.0) and y_rel == pytest.approx(0.0)
    centre = (300.0, 200.0)
    assert crop_pixel((-1.0, -1.0), centre, 220) == (190.0, 90.0)
    assert crop_pixel((1.0, 1.0), centre, 220) == (409.0, 309.0)


def test_target_is_known_only_when_enough_is_visible() -> None:
    segmentation = np.full((20, 20), -1, dtype=np.int32)
    segmentation[:5, :5] = 3
    segmentation[10:12, 10:12] = 4
    seen = perceive(segmentation, objects=[3, 4, 5], target=4, min_target_pixels=4)
    assert seen.target == 4 and seen.areas == {3: 25, 4: 4} and 5 not in seen.masks
    hidden = perceive(segmentation, objects=[3, 4, 5], target=4, min_target_pixels=5)
    assert hidden.target is None
    assert perceive(segmentation, objects=[3, 4, 5], target=5, min_target_pixels=1).target is None


def _grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 9x9 image whose bin bottom is the inner 7x7; object A at (row 4, col 4), object B at (4, 2)."""
    bottom = np.zeros((9, 9), dtype=bool)
    bottom[1:8, 1:8] = True
    a = np.zeros_like(bottom)
    a[4, 4] = True
    b = np.zeros_like(bottom)
    b[4, 2] = True
    return bottom, a, b


def test_free_space_by_hand() -> None:
    bottom, a, b = _grid()
    # Alone, A's nearest obstacle is the bin bottom's edge, 4 px away (the zero ring at row/col 0 and 8).
    assert free_space_of(a, np.zeros_like(a), bottom) == pytest.approx(4.0)
    # B sits 2 px to A's left.
    assert free_space_of(a, b, bottom) == pytest.approx(2.0)
    # B: 2 px from A, 2 px from the left edge (col 0).
    values = free_space({1: a, 2: b}, bottom)
    assert values == {1: pytest.approx(2.0), 2: pytest.approx(2.0)}
    assert free_space_of(np.zeros_like(a), b, bottom) == 0.0


def test_push_reward_by_hand() -> None:
    bottom, a, b = _grid()
    before = free_space({1: a, 2: b}, bottom)
    moved = np.zeros_like(a)
    moved[4, 5] = True  # push A one pixel away from B
    after = free_space({1: moved, 2: b}, bottom)
    # A: 2 -> 3 (B now 3 px away, the right edge 3 px away); B: 2 -> 2 (left edge still 2 px away).
    assert after == {1: pytest.approx(3.0), 2: pytest.approx(2.0)}
    assert push_reward(before, after, ooi=1) == pytest.approx((10 * 1.0 + 0.0) / 11)
    # Packing A against B is negative.
    packed = np.zeros_like(a)
    packed[4, 3] = True
    assert push_reward(before, free_space({1: packed, 2: b}, bottom), ooi=1) < 0
    assert push_reward({1: 1.0}, {1: 2.0}, ooi=1) == pytest.approx(10 / 11)


def test_bin_bottom_mask_covers_the_bin_floor_in_the_render(world: World) -> None:
    from mssearch.sim.objects import builtin_kinds

    region = (world.drop_region.low + world.drop_region.high) / 2.0
    world.arrange([(builtin_kinds()[9], [*region, 0.06], [0, 0, 0, 1])])  # nothing in the bin
    frame = world.render()
    mask = bin_bottom_mask(world.bin_bottom_pixels(), frame.depth.shape)
    floor = frame.segmentation == world.bin.body
    # The floor region of the mask shows the bin (its floor), and the bin floor's pixels lie inside it.
    assert floor[mask].mean() > 0.98
    depth_at_floor = world.camera.position[2] - world.bin.floor_top
    assert np.median(frame.depth[mask]) == pytest.approx(depth_at_floor, abs=0.003)
    assert math.isclose(mask.mean(), 0.3, abs_tol=0.2)

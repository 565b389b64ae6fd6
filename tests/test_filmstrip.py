"""The filmstrip of one stride (paper Figure 6): its period, its frames and its picture."""

import numpy as np
import pytest

from creeper_addon import filmstrip
from creeper_addon.filmstrip import (COLUMNS, GAP, TILES, compose, shrink, stride_period,
                                     strip_frames, strip_size)

FPS = 24


def walker(period_s, seconds=6.0, speed=0.4):
    """A two-legged stick walker travelling at `speed` m/s whose legs swing with `period_s`,
    the left leg half a period after the right one: (F, 3, 2) hip, left foot, right foot."""
    t = np.arange(int(seconds * FPS)) / FPS
    hip = np.column_stack([speed * t, 0.8 + 0.02 * np.cos(4 * np.pi * t / period_s)])
    phase = 2 * np.pi * t / period_s
    left = hip + np.column_stack([0.3 * np.sin(phase), -0.8 + 0.1 * np.maximum(0, np.cos(phase))])
    right = hip + np.column_stack([0.3 * np.sin(phase + np.pi),
                                   -0.8 + 0.1 * np.maximum(0, np.cos(phase + np.pi))])
    return np.stack([hip, left, right], axis=1)


@pytest.mark.parametrize("period_s", [0.5, 0.8, 1.25])
def test_the_stride_period_is_the_legs_swing_not_the_travel(period_s):
    period = stride_period(walker(period_s), FPS)
    assert abs(period - period_s * FPS) <= 0.5


def test_a_walk_shorter_than_two_strides_has_no_period():
    assert stride_period(walker(0.8, seconds=1.2), FPS) is None


def test_a_creature_slowly_sagging_has_no_stride():
    """Its pose changes less over short lags than long ones, but never comes back."""
    points = np.repeat(walker(0.8)[:1], 6 * FPS, axis=0)
    points[:, :, 1] *= np.linspace(1.0, 0.5, len(points))[:, None]
    assert stride_period(points, FPS) is None


def test_the_strip_spans_one_stride_in_the_middle_of_the_walk():
    chosen = strip_frames(240, 20, FPS)
    assert len(chosen) == TILES and chosen[-1] - chosen[0] == 20
    assert np.all(np.diff(chosen) > 0)
    assert abs((chosen[0] + chosen[-1]) / 2 - 239 / 2) <= 1


def test_without_a_period_the_strip_spans_a_second_or_the_whole_walk():
    chosen = strip_frames(240, None, FPS)
    assert chosen[-1] - chosen[0] == FPS
    chosen = strip_frames(13, None, FPS)
    assert chosen[0] == 0 and chosen[-1] == 12


def test_shrinking_averages_each_block():
    image = np.zeros((4, 4, 4), np.uint8)
    image[:2, :2] = [200, 100, 0, 255]
    image[0, 0] = [0, 0, 0, 255]
    small = shrink(image, 2)
    assert small.shape == (2, 2, 4)
    assert small[0, 0].tolist() == [150, 75, 0, 255] and small[1, 1].tolist() == [0, 0, 0, 0]


@pytest.mark.parametrize("width,height", [(96, 54), (960, 540)])
def test_the_strip_tiles_the_frames_in_order_left_to_right_then_down(width, height):
    frames = [np.full((height, width, 4), [10 * k, 0, 0, 255], np.uint8) for k in range(TILES)]
    strip = compose(frames)
    strip_w, strip_h = strip_size(width, height)
    assert strip.shape == (strip_h, strip_w, 4)
    tile_w = (strip_w - (COLUMNS - 1) * GAP) // COLUMNS
    rows = -(-TILES // COLUMNS)
    tile_h = (strip_h - (rows - 1) * GAP) // rows
    assert tile_w <= filmstrip.TILE_WIDTH * 1.5
    for k in range(TILES):
        row, column = divmod(k, COLUMNS)
        centre = strip[row * (tile_h + GAP) + tile_h // 2, column * (tile_w + GAP) + tile_w // 2]
        assert centre.tolist() == [10 * k, 0, 0, 255]
    assert strip[tile_h + GAP // 2, 0].tolist() == list(filmstrip.BACKGROUND)


def test_frames_of_different_sizes_are_refused():
    frames = [np.zeros((54, 96, 4), np.uint8)] * (TILES - 1) + [np.zeros((50, 96, 4), np.uint8)]
    with pytest.raises(ValueError, match="one size"):
        compose(frames)

"""The follow camera's smoothing and framing."""

import math

import numpy as np
import pytest

from creeper_addon.bake_camera import (CAMERA_MARGIN, follow_camera, moving_average,
                                       sun_location)


def test_a_moving_average_keeps_constants_and_straight_lines_and_smooths_steps():
    assert np.allclose(moving_average(np.full((10, 2), 3.0), 5), 3.0)
    ramp = np.arange(20.0)[:, None]
    smooth = moving_average(ramp, 5)
    assert smooth.shape == ramp.shape
    assert np.allclose(smooth[2:-2], ramp[2:-2])          # centred: a ramp stays on itself
    step = np.repeat([0.0, 1.0], 10)[:, None]
    smoothed = moving_average(step, 4)
    assert np.all(np.diff(smoothed[:, 0]) >= 0) and 0 < smoothed[10, 0] < 1
    assert moving_average(step, 1) is not None and np.array_equal(moving_average(step, 1), step)


def in_picture(frames, camera, aspect, sensor_width, lens):
    """Largest share of the half picture any point reaches (1: its edge), seen from the camera
    looking along +Y pitched down."""
    worst = 0.0
    half = 0.5 * sensor_width / lens          # tan of half the field along the longer side
    half_x, half_z = (half, half / aspect) if aspect >= 1 else (half * aspect, half)
    c, s = math.cos(camera.pitch), math.sin(camera.pitch)
    for f, points in enumerate(frames):
        rel = np.column_stack([points[:, 0], np.zeros(len(points)), points[:, 1]]) \
            - camera.path[f]
        forward = rel[:, 1] * c - rel[:, 2] * s
        up = rel[:, 1] * s + rel[:, 2] * c
        worst = max(worst, np.max(np.abs(rel[:, 0]) / forward / half_x),
                    np.max(np.abs(up) / forward / half_z))
    return worst


@pytest.mark.parametrize("aspect", [16 / 9, 0.6])
def test_every_point_stays_in_the_picture_on_every_frame(aspect):
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 10.0, 241)[:, None]
    # A creature walking 5 m forward, bobbing, its four points around its centre.
    body = np.array([[-0.3, 0.0], [0.3, 0.0], [0.0, 0.4], [0.1, 0.8]])
    frames = body + np.stack([0.5 * t, 0.1 * np.sin(3 * t)], axis=-1) \
        + rng.normal(0, 0.02, (len(t), 4, 2))
    camera = follow_camera(frames, 24.0, aspect, 36.0, 50.0, size=0.8)
    assert camera.path.shape == (len(t), 3)
    assert np.all(camera.path[:, 1] < 0), "in front of the drawing plane, looking at it"
    worst = in_picture(frames, camera, aspect, 36.0, 50.0)
    assert worst < 1.0
    assert worst > 0.5 / CAMERA_MARGIN, "not so far back that the creature is tiny"


def test_the_camera_follows_the_creature_forward():
    t = np.linspace(0.0, 4.0, 97)[:, None, None]
    frames = np.array([[0.0, 0.0], [0.5, 0.5]]) + t * np.array([1.0, 0.0])
    camera = follow_camera(frames, 24.0, 1.5, 36.0, 50.0, size=0.5)
    assert camera.path[-1, 0] - camera.path[0, 0] == pytest.approx(4.0, abs=0.6)
    assert np.allclose(camera.path[:, 1], camera.path[0, 1])   # the same distance throughout


def test_the_sun_is_above_the_creature_at_its_start():
    frames = np.array([[[1.0, 0.0], [3.0, 2.0]], [[9.0, 9.0], [9.0, 9.0]]])
    assert np.allclose(sun_location(frames, 2.0), [2.0, 0.0, 1.0 + 6.0])

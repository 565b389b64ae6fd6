"""The framing of a bake's follow camera and light.

The camera looks at the creature from the front (its local -Y), down by CAMERA_PITCH, following
the centre of its points averaged over CAMERA_SMOOTHING seconds, far enough back that every point
stays in the picture on every frame, with a margin.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .bake_space import to_local

CAMERA_PITCH = math.radians(12.0)
"""The follow camera looks down this much, so the ground's top shows."""
CAMERA_SMOOTHING = 1.0
"""seconds: the follow camera tracks the creature's centre averaged over this window."""
CAMERA_MARGIN = 1.15
"""The follow camera's picture is this much wider than the creature's farthest reach."""
MIN_WIDTH = 0.3
"""The picture is at least this share of the creature's size wide (a creature that hardly moves
is not filmed from up close)."""


class CameraPath(NamedTuple):
    path: np.ndarray
    """(F, 3): the camera's location on every frame, in the creature's local space."""
    distance: float
    """How far back from the creature's centre the camera is, in the frames' units."""
    pitch: float
    """radians: how far the camera looks down (it looks along local +Y, tilted down by this)."""


def moving_average(values, window: int) -> np.ndarray:
    """Centred moving average along axis 0, the ends padded with their values."""
    values = np.asarray(values, dtype=np.float64)
    if window < 2:
        return values
    pad = window // 2
    padded = np.concatenate([np.repeat(values[:1], pad, 0), values,
                             np.repeat(values[-1:], window - 1 - pad, 0)])
    cumulative = np.cumsum(np.concatenate([np.zeros_like(values[:1]), padded]), axis=0)
    return (cumulative[window:] - cumulative[:-window]) / window


def follow_camera(frames, fps: float, aspect: float, sensor_width: float, lens: float,
                  size: float) -> CameraPath:
    """The follow camera for `frames` (F, P, 2) in the drawing plane, played at `fps`: a picture
    of `aspect` (width / height) through a lens of focal length `lens` on a sensor
    `sensor_width` wide (both mm; the sensor spans the picture's longer side, Blender's sensor fit
    AUTO); `size` is the creature's (see bake_space.creature_size)."""
    frames = np.asarray(frames, dtype=np.float64)
    centre = moving_average(frames.mean(axis=1), max(1, int(round(CAMERA_SMOOTHING * fps))))
    reach = np.abs(frames - centre[:, None, :]).max(axis=(0, 1))
    width = CAMERA_MARGIN * 2.0 * max(reach[0], reach[1] * aspect, MIN_WIDTH * size)
    span = width if aspect >= 1.0 else width / aspect
    distance = 0.5 * span / math.tan(math.atan(0.5 * sensor_width / lens))
    path = to_local(centre)
    path[:, 1] -= distance * math.cos(CAMERA_PITCH)
    path[:, 2] += distance * math.sin(CAMERA_PITCH)
    return CameraPath(path, distance, CAMERA_PITCH)


def sun_location(frames, size: float) -> np.ndarray:
    """(3,): where the bake's sun goes, above the creature's first centre by 3 sizes."""
    return to_local(np.asarray(frames, dtype=np.float64)[0].mean(axis=0)) + (0.0, 0.0, 3.0 * size)

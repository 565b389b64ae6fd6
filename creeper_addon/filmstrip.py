"""A filmstrip of one stride, like the paper's Figure 6 ("some frames from an animation of the walk
after training"): a few rendered frames spread over one stride period, tiled in a grid.

Numpy only: the frames come in as (H, W, 4) uint8 RGBA arrays (row 0 at the top, as png.py has
them) and the strip goes out the same way, for png.encode_png.
"""

from __future__ import annotations

import math

import numpy as np

from .stride import find_period

MIN_STRIDE_SECONDS = 0.25
"""seconds: no stride is taken to be shorter (a pose matches itself at small lags)."""
NO_STRIDE_SECONDS = 1.0
"""seconds: the span of a filmstrip of a walk in which no stride repeats."""
TILES = 6
"""frames in a filmstrip: the first and the last one stride apart, so they show the same pose
on ground moved on by one stride length."""
COLUMNS = 3
TILE_WIDTH = 480
"""pixels: frames wider than this are shrunk by a whole factor to about this width."""
GAP = 4
"""pixels between tiles."""
BACKGROUND = (255, 255, 255, 255)


def stride_period(points, fps: float) -> int | None:
    """Frames in one stride of the walk `points` (F, P, 2), positions of every point on every
    frame, or None if no stride repeats within half the walk. The pose is the points about their
    centre (travel does not count); its mean squared change over a lag dips wherever the pose
    comes back, and the stride is the first deep dip from MIN_STRIDE_SECONDS on, as the walk
    cycle finds it (stride.find_period)."""
    points = np.asarray(points, dtype=np.float64)
    pose = points - points.mean(axis=1, keepdims=True)
    lags = np.arange(1, len(pose) // 2 + 1)
    if len(lags) < 3:
        return None
    distance = np.array([0.0] + [np.mean((pose[lag:] - pose[:-lag]) ** 2) for lag in lags])
    period = find_period(distance, int(math.ceil(MIN_STRIDE_SECONDS * fps)))
    return None if period is None else int(round(period))


def strip_frames(n_frames: int, period: int | None, fps: float) -> np.ndarray:
    """Indices of the TILES frames of the filmstrip out of `n_frames`: spread over one stride of
    `period` frames in the middle of the walk (over NO_STRIDE_SECONDS if there is none)."""
    span = period if period is not None else int(round(NO_STRIDE_SECONDS * fps))
    span = min(span, n_frames - 1)
    first = (n_frames - 1 - span) // 2
    return first + np.rint(np.linspace(0.0, span, TILES)).astype(np.int64)


def shrink(image, factor: int) -> np.ndarray:
    """An (H, W, 4) uint8 image shrunk by a whole `factor` (the mean of each factor x factor
    block; rows and columns beyond the last whole block are dropped)."""
    image = np.asarray(image)
    if factor <= 1:
        return image.astype(np.uint8)
    h, w = image.shape[0] // factor, image.shape[1] // factor
    blocks = image[:h * factor, :w * factor].reshape(h, factor, w, factor, -1)
    return np.rint(blocks.mean(axis=(1, 3))).astype(np.uint8)


def shrink_factor(width: int) -> int:
    return max(1, int(round(width / TILE_WIDTH)))


def strip_size(width: int, height: int) -> tuple[int, int]:
    """(width, height) in pixels of the filmstrip of frames `width` x `height`."""
    factor = shrink_factor(width)
    rows = -(-TILES // COLUMNS)
    return (COLUMNS * (width // factor) + (COLUMNS - 1) * GAP,
            rows * (height // factor) + (rows - 1) * GAP)


def compose(frames) -> np.ndarray:
    """The filmstrip of TILES frames ((H, W, 4) uint8, all one size), left to right and then top
    to bottom, as one (H', W', 4) uint8 image of strip_size."""
    if len(frames) != TILES:
        raise ValueError(f"a filmstrip takes {TILES} frames, not {len(frames)}")
    height, width = frames[0].shape[:2]
    if any(frame.shape[:2] != (height, width) for frame in frames):
        raise ValueError("the frames of a filmstrip must all be one size")
    factor = shrink_factor(width)
    tiles = [shrink(frame, factor) for frame in frames]
    tile_h, tile_w = tiles[0].shape[:2]
    strip_w, strip_h = strip_size(width, height)
    strip = np.empty((strip_h, strip_w, 4), np.uint8)
    strip[:] = BACKGROUND
    for k, tile in enumerate(tiles):
        row, column = divmod(k, COLUMNS)
        top, left = row * (tile_h + GAP), column * (tile_w + GAP)
        strip[top:top + tile_h, left:left + tile_w] = tile
    return strip

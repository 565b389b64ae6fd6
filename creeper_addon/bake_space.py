"""Where a bake is built: the creature's drawing plane in its local space, in Blender units.

The engine works in metres in the plane (x forward, y up); a creature is drawn in its object's
local XZ plane, in Blender units of which there are `units_per_metre` in a metre (1 / the scene's
Unit Scale). Bakes and previews are built in those units, in that plane.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .model import Model

MIN_SIZE = 0.1
"""metres: the smallest creature size everything around a bake is scaled by."""


def to_local(points_2d, y: float = 0.0) -> np.ndarray:
    """Plane (x, y) points (..., 2) as the creature's local (x, y, z) (..., 3): the plane is
    local XZ, at local Y = `y`."""
    points_2d = np.asarray(points_2d, dtype=np.float64)
    out = np.full(points_2d.shape[:-1] + (3,), y, dtype=np.float64)
    out[..., 0], out[..., 2] = points_2d[..., 0], points_2d[..., 1]
    return out


def in_scene_units(model: Model, frames, terrain_points, metres_per_unit: float):
    """The engine's model, frames (F, P·2) and terrain (K, 2), in metres, as the model, frames
    (F, P, 2) and terrain (K, 2) in Blender units that bakes and previews are built of."""
    frames = np.asarray(frames, dtype=np.float64)
    return (dataclasses.replace(model, points=model.points / metres_per_unit),
            frames.reshape(len(frames), model.n_points, 2) / metres_per_unit,
            np.asarray(terrain_points, dtype=np.float64) / metres_per_unit)


def creature_size(model: Model, metres_per_unit: float) -> float:
    """The drawn figure's larger extent (of a model in Blender units, see in_scene_units; at
    least MIN_SIZE), the unit everything around it is scaled by."""
    return max(float(np.ptp(model.points, axis=0).max()), MIN_SIZE / metres_per_unit)

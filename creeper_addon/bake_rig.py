"""The pose math of a bake's rig: one bone per line, keyed so that it follows the simulation
exactly.

Every bone is unparented, drawn from its line's point i (head) to point j (tail) in the
creature's local XZ plane, and keyed with location, rotation about the axis normal to that plane
(local Y) and stretch along its length (its own Y, Blender's bone axis): its deformation then takes
the drawn head to point i's simulated position and the drawn tail to point j's. Each vertex
follows, fully, the first bone it is an end of, so it lands on its simulated point at every key.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .bake_space import to_local
from .model import Model


class BonePose(NamedTuple):
    """Pose channels per frame and bone, in each bone's rest frame (Blender's pose bone
    location, rotation_quaternion and scale)."""
    location: np.ndarray
    """(F, B, 3): the head's move from its rest position."""
    quaternion: np.ndarray
    """(F, B, 4) (w, x, y, z): the turn in the drawing plane."""
    stretch: np.ndarray
    """(F, B): length over drawn length (scale along the bone's Y)."""


def bone_names(model: Model) -> list[str]:
    """One bone per line, named after its two points."""
    return [f"p{i}-p{j}" for i, j in model.lines.tolist()]


def bone_pose(model: Model, frames, rest_matrices) -> BonePose:
    """The pose that puts every bone on its line in every frame. `model` as drawn and `frames`
    (F, P, 2) of its points, both in the drawing plane; `rest_matrices` (B, 4, 4): each bone's
    rest matrix in the rig's space (Blender's Bone.matrix_local), whose Y axis runs from head to
    tail."""
    frames = np.asarray(frames, dtype=np.float64)
    rest = np.asarray(rest_matrices, dtype=np.float64)
    lines = model.lines
    rotation, head_rest = rest[:, :3, :3], rest[:, :3, 3]
    head = to_local(frames[:, lines[:, 0]])
    direction = frames[:, lines[:, 1]] - frames[:, lines[:, 0]]
    drawn = model.points[lines[:, 1]] - model.points[lines[:, 0]]
    # A rotation by theta about +Y turns the XZ-plane angle atan2(z, x) by -theta.
    theta = np.unwrap(np.arctan2(drawn[:, 1], drawn[:, 0])
                      - np.arctan2(direction[..., 1], direction[..., 0]), axis=0)
    stretch = np.hypot(direction[..., 0], direction[..., 1]) / np.hypot(drawn[:, 0], drawn[:, 1])
    # Pose channels are in the bone's rest frame: location R^T (head - head_rest), and the
    # rotation axis +Y seen from the bone, which is R^T (0, 1, 0), row 1 of R.
    location = np.einsum("bji,fbj->fbi", rotation, head - head_rest)
    quaternion = np.empty(theta.shape + (4,))
    quaternion[..., 0] = np.cos(theta / 2)
    quaternion[..., 1:] = np.sin(theta / 2)[..., None] * rotation[:, 1, :]
    return BonePose(location, quaternion, stretch)


def vertex_owners(model: Model) -> np.ndarray:
    """(P,): the bone (line index) each point follows, the first line it is an end of; -1 for a
    point on no line."""
    points, first = np.unique(model.lines.ravel(), return_index=True)
    owner = np.full(model.n_points, -1)
    owner[points] = first // 2
    return owner

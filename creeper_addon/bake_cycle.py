"""The numbers of a walk cycle's rig (issue 16): one loop of cycle.Cycle in Blender units, and the
root bone that carries its forward travel.

A cycle's rig is the bake's rig (bake_rig) with one more bone, the root, at the creature's
origin; every line bone is its child. The root's pose is a pure translation, so a child keyed
with bake_rig.bone_pose of the in-place frames lands on its line of the frames with the root's
motion added back: a child's pose is parent_pose · parent_rest⁻¹ · child_rest · child_basis, and
parent_rest · T(location) · parent_rest⁻¹ is the translation by the root's rest rotation applied to
its location.

A line bone that turns an odd number of whole turns over the loop ends on the negated quaternion
of its first key (q and -q are one rotation, and a path of rotations that turns once round cannot
close on the quaternions, whose sphere covers the rotations twice): keyed so, a Cycles modifier
would jump from -q to q at the seam, and Blender, which blends quaternion channels one by one
(between keys, in the NLA), would swing the bone through another rotation there. Such a bone is
keyed instead by its one angle about its local Z axis (the rig's bones are rolled so that Z is
normal to the drawing plane), repeating with offset: the angle runs on by its whole turns each loop.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .bake_space import to_local
from .cycle import Cycle

ROOT_BONE = "root"
ROOT_LENGTH_SHARE = 0.25
"""the root bone's length as a share of the creature's size (it only has to be seen)."""


class LoopFrames(NamedTuple):
    """One loop in Blender units: frames[0] == frames[-1], and the root's track."""
    frames: np.ndarray
    """(F, P, 2) the points in place (the root's motion taken off)."""
    root: np.ndarray
    """(F, 2) the root's travel from (0, 0); all zeros in place."""

    def with_root(self) -> np.ndarray:
        """(F, P, 2) the points where they are seen, root motion added."""
        return self.frames + self.root[:, None, :]


def loop_frames(cycle: Cycle, metres_per_unit: float, in_place: bool = False) -> LoopFrames:
    """The cycle's frames and root track in Blender units; `in_place` drops the root motion."""
    root = np.zeros_like(cycle.root) if in_place else cycle.root / metres_per_unit
    return LoopFrames(cycle.frames / metres_per_unit, root)


def root_bone_ends(size: float) -> tuple[np.ndarray, np.ndarray]:
    """(head, tail) of the root bone in the rig's space: at the creature's origin, pointing up
    (local +Z) so that it stands apart from the line bones drawn in the XZ plane."""
    return np.zeros(3), np.array([0.0, 0.0, ROOT_LENGTH_SHARE * size])


def root_location(root, rest_matrix) -> np.ndarray:
    """(F, 3) the root bone's location channel, in its rest frame (Bone.matrix_local
    `rest_matrix`), that moves it along the plane's `root` (F, 2): R^T (to_local(root))."""
    rotation = np.asarray(rest_matrix, dtype=np.float64)[:3, :3]
    return to_local(root) @ rotation


def forward_channel(rest_matrix) -> int:
    """The index of the root's location channel that carries the forward travel (local +X)."""
    rotation = np.asarray(rest_matrix, dtype=np.float64)[:3, :3]
    return int(np.argmax(np.abs(rotation[0])))


def odd_turns(quaternion) -> np.ndarray:
    """(B,) bool: the bones whose (F, B, 4) quaternion keys, continuous as bake_rig.bone_pose makes
    them, end on the negation of their first key: an odd number of whole turns over the loop."""
    quaternion = np.asarray(quaternion, dtype=np.float64)
    return np.einsum("bi,bi->b", quaternion[0], quaternion[-1]) < 0


def z_angles(quaternion, rest_matrices) -> np.ndarray:
    """(F, B) radians: each bone's pose rotation as one angle about its local Z axis (its
    rotation_euler[2]), continuous over the frames, from bake_rig.bone_pose's (F, B, 4) quaternions
    and the bones' (B, 4, 4) rest matrices (Bone.matrix_local). A bone must be rolled so that its
    local Z is the drawing plane's normal (±Y of the rig), about which every pose turns it."""
    quaternion = np.asarray(quaternion, dtype=np.float64)
    axis = np.asarray(rest_matrices, dtype=np.float64)[:, 1, :3]      # R^T (0, 1, 0)
    if not np.allclose(np.abs(axis[:, 2]), 1.0, atol=1e-6):
        raise ValueError("a bone's local Z is not normal to the drawing plane: roll it so")
    # About an axis (0, 0, ±1), (w, x, y, z) = (cos φ/2, 0, 0, sin φ/2) for a turn φ about +Z.
    return 2.0 * np.unwrap(np.arctan2(quaternion[..., 3], quaternion[..., 0]), axis=0)


def cycle_figures(cycle: Cycle) -> dict:
    """What the Bake panel shows of a baked cycle, by the bake settings' property names."""
    return {"cycle_period_s": cycle.period_s, "cycle_period_frames": cycle.period_frames,
            "cycle_stride_m": cycle.stride_m, "cycle_speed_m_s": cycle.speed_m_s,
            "cycle_closure_pct": cycle.closure_error_pct, "cycle_strides": cycle.strides,
            "cycle_frames": cycle.frame_count,
            "cycle_confirmed_by": " and ".join(cycle.confirmed_by())}


def loop_camera_path(path, root) -> np.ndarray:
    """(F, 3) a follow camera's path for a loop: where bake_camera.follow_camera puts it for the
    in-place frames, on average, carried along by the root's (F, 2) travel, so that it moves at
    the loop's constant speed and repeats with its offset."""
    return np.asarray(path, dtype=np.float64).mean(axis=0) + to_local(root)

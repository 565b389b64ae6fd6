"""The rig's pose math: every bone follows its line exactly."""

import math

import numpy as np
import pytest

from creeper_addon.bake_rig import bone_names, bone_pose, vertex_owners
from creeper_addon.bake_space import to_local
from creeper_addon.model import Model


def model_of(points, lines):
    points = np.asarray(points, float)
    n = len(lines)
    return Model(name="test", points=points, lines=np.asarray(lines), mass=np.ones(len(points)),
                 rigidity=np.ones(n), muscle=np.zeros(n, bool))


def rest_matrix(head, tail):
    """A bone's rest matrix as Blender makes it from head and tail with its Z axis rolled to
    -Y (align_roll((0, -1, 0))): Y along the bone."""
    y = tail - head
    y = y / np.linalg.norm(y)
    z = np.array([0.0, -1.0, 0.0])
    x = np.cross(y, z)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, z, head
    return m


def quaternion_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def posed_ends(rest, pose, f, b, length):
    """Where the posed bone's head and tail are: rest @ T(location) R(q) S(1, stretch, 1)."""
    rotation, head_rest = rest[b][:3, :3], rest[b][:3, 3]
    head = head_rest + rotation @ pose.location[f, b]
    tail = head_rest + rotation @ (pose.location[f, b] + quaternion_matrix(pose.quaternion[f, b])
                                   @ np.array([0.0, pose.stretch[f, b] * length, 0.0]))
    return head, tail


def test_a_bone_turned_a_quarter_and_stretched_is_keyed_so():
    model = model_of([[0.0, 0.0], [1.0, 0.0]], [[0, 1]])
    local = to_local(model.points)
    rest = np.array([rest_matrix(local[0], local[1])])
    # Frame 1: the line now points straight up and is half as long again, moved by (2, 1).
    frames = np.array([[[0.0, 0.0], [1.0, 0.0]], [[2.0, 1.0], [2.0, 2.5]]])
    pose = bone_pose(model, frames, rest)
    assert np.allclose(pose.location[0], 0.0) and np.allclose(pose.quaternion[0], [1, 0, 0, 0])
    assert pose.stretch[1, 0] == pytest.approx(1.5)
    # Up from along +x in the XZ plane: a quarter turn, w = cos(45°).
    assert abs(pose.quaternion[1, 0, 0]) == pytest.approx(math.cos(math.pi / 4))
    assert np.linalg.norm(pose.quaternion[1, 0]) == pytest.approx(1.0)
    head, tail = posed_ends(rest, pose, 1, 0, 1.0)
    assert np.allclose(head, [2.0, 0.0, 1.0]) and np.allclose(tail, [2.0, 0.0, 2.5])


def test_every_bone_of_a_moving_figure_lands_on_its_line():
    rng = np.random.default_rng(3)
    model = model_of([[0.0, 1.0], [0.4, 1.0], [0.2, 1.3], [-0.1, 0.0]],
                     [[0, 1], [1, 2], [2, 0], [0, 3]])
    local = to_local(model.points)
    rest = np.array([rest_matrix(local[i], local[j]) for i, j in model.lines])
    # A slow spin through more than a full turn, with noise: the angles must unwrap.
    angle = np.linspace(0.0, 7.0, 40)[:, None]
    drawn = model.points - model.points.mean(axis=0)
    frames = np.stack([np.cos(angle) * drawn[:, 0] - np.sin(angle) * drawn[:, 1],
                       np.sin(angle) * drawn[:, 0] + np.cos(angle) * drawn[:, 1]], axis=-1)
    frames = frames + rng.normal(0.0, 0.01, frames.shape)
    pose = bone_pose(model, frames, rest)
    assert np.all(np.abs(np.diff(pose.quaternion, axis=0)).max(axis=(1, 2)) < 0.2), "continuous"
    target = to_local(frames)
    for f in range(len(frames)):
        for b, (i, j) in enumerate(model.lines):
            length = np.linalg.norm(model.points[j] - model.points[i])
            head, tail = posed_ends(rest, pose, f, b, length)
            assert np.allclose(head, target[f, i]) and np.allclose(tail, target[f, j])


def test_each_point_follows_the_first_line_it_is_an_end_of():
    model = model_of([[0, 0], [1, 0], [2, 0], [3, 0], [9, 9]], [[1, 2], [0, 1], [2, 3]])
    assert vertex_owners(model).tolist() == [1, 0, 0, 2, -1]
    assert bone_names(model) == ["p1-p2", "p0-p1", "p2-p3"]

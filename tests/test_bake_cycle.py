"""A walk cycle's rig: line bones under one root bone that carries the forward travel land on
their lines of the loop with its root motion added back."""

import numpy as np
import pytest

from creeper_addon.bake_cycle import (cycle_figures, forward_channel, loop_camera_path, loop_frames,
                                      root_bone_ends, root_location)
from creeper_addon.bake_rig import bone_pose
from creeper_addon.bake_space import to_local
from creeper_addon.cycle import Cycle
from creeper_addon.model import Model


def rolled_rest(head, tail):
    """Bone.matrix_local of a bone from head to tail with its Z axis rolled towards -Y."""
    y = (tail - head) / np.linalg.norm(tail - head)
    z = np.array([0.0, -1.0, 0.0])
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = np.cross(y, z), y, z, head
    return m


def translation(v):
    m = np.eye(4)
    m[:3, 3] = v
    return m


def a_cycle():
    """Two strides of a triangle rocking in place while its root travels 0.6 m."""
    points = np.array([[0.0, 0.5], [0.4, 0.5], [0.2, 0.9]])
    t = np.linspace(0.0, 1.0, 21)[:, None, None]
    frames = points + 0.05 * np.sin(2 * np.pi * t) * np.array([1.0, 0.5])
    frames[-1] = frames[0]
    root = np.zeros((21, 2))
    root[:, 0] = np.linspace(0.0, 0.6, 21)
    model = Model(name="tri", points=points, lines=np.array([[0, 1], [1, 2], [2, 0]]),
                  mass=np.ones(3), rigidity=np.ones(3), muscle=np.zeros(3, bool))
    cycle = Cycle(model_name="tri", fps=30.0, strides=2, period_s=1 / 3, period_frames=10.0,
                  stride_m=0.3, speed_m_s=0.9, closure_error_pct=1.5, match_pct=1.0, slide_mm=0.0,
                  start_time=3.0, body_length=0.5, frames=frames, root=root,
                  touch=np.zeros((21, 3), bool), planted=np.zeros((21, 3), bool))
    return model, cycle


def test_line_bones_under_the_root_land_on_their_lines_with_the_root_motion_added():
    model, cycle = a_cycle()
    loop = loop_frames(cycle, metres_per_unit=0.5)
    scene_model = Model(name="tri", points=model.points / 0.5, lines=model.lines,
                        mass=model.mass, rigidity=model.rigidity, muscle=model.muscle)
    local = to_local(scene_model.points)
    rest = np.array([rolled_rest(local[i], local[j]) for i, j in model.lines])
    root_rest = rolled_rest(*root_bone_ends(2.0))
    pose = bone_pose(scene_model, loop.frames, rest)
    root = root_location(loop.root, root_rest)
    target = to_local(loop.with_root())
    for f in range(len(loop.frames)):
        # Blender's child pose: parent_pose · parent_rest⁻¹ · child_rest · child_basis.
        parent = root_rest @ translation(root[f]) @ np.linalg.inv(root_rest)
        for b, (i, j) in enumerate(model.lines):
            basis = translation(pose.location[f, b])
            w, x, y, z = pose.quaternion[f, b]
            basis[:3, :3] = np.array([
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]) \
                @ np.diag([1.0, pose.stretch[f, b], 1.0])
            posed = parent @ rest[b] @ basis
            length = np.linalg.norm(local[j] - local[i])
            assert np.allclose(posed[:3, 3], target[f, i])
            assert np.allclose((posed @ [0.0, length, 0.0, 1.0])[:3], target[f, j])


def test_the_forward_travel_is_on_one_root_channel_and_in_place_has_none():
    _, cycle = a_cycle()
    root_rest = rolled_rest(*root_bone_ends(1.0))
    forward = forward_channel(root_rest)
    location = root_location(loop_frames(cycle, 0.01).root, root_rest)
    assert np.allclose(location[:, forward], cycle.root[:, 0] / 0.01)
    assert np.allclose(np.delete(location, forward, axis=1), 0.0)
    in_place = loop_frames(cycle, 0.01, in_place=True)
    assert not in_place.root.any()
    assert np.allclose(in_place.frames, cycle.frames / 0.01)
    assert np.array_equal(in_place.frames[0], in_place.frames[-1])


def test_the_panel_figures_are_the_cycles():
    _, cycle = a_cycle()
    figures = cycle_figures(cycle)
    assert figures["cycle_frames"] == 20 and figures["cycle_strides"] == 2
    assert figures["cycle_stride_m"] == pytest.approx(0.3)
    assert figures["cycle_closure_pct"] == pytest.approx(1.5)


def test_the_loops_camera_moves_with_the_root_alone():
    _, cycle = a_cycle()
    path = np.random.default_rng(1).normal(size=(21, 3))
    moved = loop_camera_path(path, cycle.root)
    assert np.allclose(moved[-1] - moved[0], [0.6, 0.0, 0.0])
    assert np.allclose(np.diff(moved, axis=0), [0.03, 0.0, 0.0])

"""A walk cycle's rig: line bones under one root bone that carries the forward travel land on
their lines of the loop with its root motion added back."""

import numpy as np
import pytest

from creeper_addon.bake_cycle import (cycle_figures, forward_channel, loop_camera_path, loop_frames,
                                      odd_turns, root_bone_ends, root_location, z_angles)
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


def quaternion_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def spinning_loop(turns, frame_count=24):
    """A triangle whose corner 2 goes `turns` times round corner 1 over the loop (frames[-1] ==
    frames[0]), its bones rolled as the rig rolls them; (model, rest, pose)."""
    points = np.array([[0.0, 0.5], [0.4, 0.5], [0.6, 0.5]])
    angle = 2 * np.pi * turns * np.arange(frame_count + 1) / frame_count
    frames = np.repeat(points[None], frame_count + 1, axis=0)
    frames[:, 2] = points[1] + 0.2 * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    frames[-1] = frames[0]
    model = Model(name="spin", points=points, lines=np.array([[0, 1], [1, 2]]),
                  mass=np.ones(3), rigidity=np.ones(2), muscle=np.zeros(2, bool))
    local = to_local(points)
    rest = np.array([rolled_rest(local[i], local[j]) for i, j in model.lines])
    return model, rest, bone_pose(model, frames, rest)


def test_a_bone_turning_round_once_per_loop_is_keyed_by_an_angle_that_runs_on_a_turn():
    model, rest, pose = spinning_loop(turns=1)
    # As quaternions the loop cannot close: the spinning bone ends on its first key negated.
    assert np.allclose(pose.quaternion[-1, 1], -pose.quaternion[0, 1])
    assert list(odd_turns(pose.quaternion)) == [False, True]
    angle = z_angles(pose.quaternion[:, [1]], rest[[1]])[:, 0]
    assert abs(angle[-1] - angle[0]) == pytest.approx(2 * np.pi)
    assert np.abs(np.diff(angle)).max() < 2 * np.pi / 24 + 1e-9      # continuous, one turn
    for f in range(len(angle)):
        c, s = np.cos(angle[f]), np.sin(angle[f])
        about_z = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])   # Euler (0, 0, angle)
        assert np.allclose(about_z, quaternion_matrix(pose.quaternion[f, 1]))


@pytest.mark.parametrize("turns", [0, 2])
def test_a_bone_turning_round_an_even_number_of_times_closes_on_its_quaternion(turns):
    _, _, pose = spinning_loop(turns)
    assert not odd_turns(pose.quaternion).any()
    assert np.allclose(pose.quaternion[-1], pose.quaternion[0])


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


def test_a_period_an_independent_estimate_confirms_is_shown_confirmed_with_no_warning():
    _, cycle = a_cycle()
    cycle.heights_period_s = 2 * cycle.period_s + 0.5 / cycle.fps    # two strides, half a frame
    cycle.touch_period_s = None
    assert cycle.confirmed_by() == ["heights"]
    assert cycle.warning() is None
    assert cycle_figures(cycle)["cycle_confirmed_by"] == "heights"


def test_a_period_neither_estimate_confirms_is_kept_with_a_warning_that_says_why():
    _, cycle = a_cycle()
    cycle.heights_period_s = 1.5 * cycle.period_s    # 5 frames from a whole multiple
    cycle.touch_period_s = None                      # the feet never repeat
    assert cycle.confirmed_by() == []
    assert cycle_figures(cycle)["cycle_confirmed_by"] == ""
    warning = cycle.warning()
    assert warning.startswith("warning: tri's stride of 0.333 s is confirmed neither")
    assert "heights (they repeat every 0.500 s, -5.00 frames from a multiple)" in warning
    assert "touch sensors (they never repeat)" in warning

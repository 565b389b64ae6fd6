"""The ground of a bake: a mesh's cross-section with the drawing plane, its upper envelope, and
the strip of ground a bake shows."""

import numpy as np
import pytest

from creeper_addon.bake_ground import STEP_SHIFT, cross_section, ground_strip, upper_envelope
from creeper_addon.terrain import Terrain


def box(x0, x1, y0, y1, z0, z1):
    """A closed box as vertices (8, 3), edges (12, 2) and triangles (12, 3)."""
    points = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)], float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    triangles = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    edges = np.array(sorted({tuple(sorted(e)) for a, b, c, d in quads
                             for e in ((a, b), (b, c), (c, d), (d, a))}))
    return points, edges, triangles


def test_a_box_across_the_plane_cuts_in_its_rectangle():
    a, b = cross_section(*box(-1.0, 2.0, -0.5, 0.5, -0.3, 0.4))
    cut = np.concatenate([a, b])
    assert cut[:, 0].min() == pytest.approx(-1.0) and cut[:, 0].max() == pytest.approx(2.0)
    assert cut[:, 1].min() == pytest.approx(-0.3) and cut[:, 1].max() == pytest.approx(0.4)
    # Every cut point is on the rectangle's outline.
    on_x = np.isclose(cut[:, 0], -1.0) | np.isclose(cut[:, 0], 2.0)
    on_z = np.isclose(cut[:, 1], -0.3) | np.isclose(cut[:, 1], 0.4)
    assert np.all(on_x | on_z)
    top = upper_envelope(a, b)
    assert np.allclose(top[:, 1], 0.4) and top[0, 0] == pytest.approx(-1.0)
    assert top[-1, 0] == pytest.approx(2.0)


def test_a_box_beside_the_plane_leaves_nothing():
    a, b = cross_section(*box(-1.0, 1.0, 0.2, 0.9, 0.0, 1.0))
    assert len(a) == len(b) == 0
    assert len(upper_envelope(a, b)) == 0


def test_a_box_touching_the_plane_with_a_face_leaves_that_face():
    a, b = cross_section(*box(0.0, 1.0, 0.0, 1.0, 0.0, 0.5))
    top = upper_envelope(a, b)
    assert np.allclose(top, [[0.0, 0.5], [1.0, 0.5]])


def test_the_envelope_of_two_crossing_lines_bends_where_they_cross():
    # Rising from (0, 0) to (2, 2) and falling from (0, 2) to (2, 0): a V upside down.
    top = upper_envelope(np.array([[0.0, 0.0], [0.0, 2.0]]), np.array([[2.0, 2.0], [2.0, 0.0]]))
    assert np.allclose(top, [[0.0, 2.0], [1.0, 1.0], [2.0, 2.0]])
    assert np.all(np.diff(top[:, 0]) > 0)
    Terrain(top)  # usable as terrain


def test_segments_given_backwards_or_edge_on_are_read_the_same():
    forward = upper_envelope(np.array([[0.0, 0.0]]), np.array([[1.0, 1.0]]))
    backward = upper_envelope(np.array([[1.0, 1.0], [0.5, -3.0]]),
                              np.array([[0.0, 0.0], [0.5, 3.0]]))   # plus a wall seen edge-on
    assert np.array_equal(forward, backward)


def test_a_surface_ending_above_another_keeps_both_heights_as_a_step():
    top = upper_envelope(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[1.0, 1.0], [2.0, 0.0]]))
    assert np.all(np.diff(top[:, 0]) > 0)
    assert np.allclose(top[:2], [[0.0, 1.0], [1.0, 1.0]])
    # The lower side of the step, STEP_SHIFT of its segment past it.
    assert top[2, 0] == pytest.approx(1.0 + STEP_SHIFT * 1.0) and top[2, 1] == pytest.approx(0.0)
    assert np.allclose(top[3], [2.0, 0.0])


def test_the_ground_strip_spans_the_range_on_the_terrain_and_stands_below_it():
    terrain = np.array([[-10.0, 0.0], [0.0, 1.0], [10.0, 0.0]])
    vertices, quads = ground_strip(terrain, (-5.0, 5.0), size=0.5, metre=1.0)
    k = len(vertices) // 3
    front, back, base = vertices[:k], vertices[k:2 * k], vertices[2 * k:]
    assert np.allclose(front[:, 0], [-5.0, 0.0, 5.0])
    assert np.allclose(front[:, 2], [0.5, 1.0, 0.5])             # on the terrain
    assert np.allclose(front[:, 1], -1.0) and np.allclose(back[:, 1], 1.0)   # 1 m each side
    assert np.allclose(base[:, 2], 0.5 - 0.5)                     # half a metre below its lowest
    assert quads.shape == (2 * (k - 1), 4) and quads.max() == len(vertices) - 1
    # A big creature gets a deeper strip.
    big, _ = ground_strip(terrain, (-5.0, 5.0), size=3.0, metre=1.0)
    assert np.allclose(big[:k, 1], -3.0) and np.allclose(big[2 * k:, 2], 0.5 - 3.0)

"""The ground of a bake: a mesh's cross-section with the drawing plane, its upper envelope, and
the strip of ground a bake shows."""

import numpy as np
import pytest

from creeper_addon.bake_ground import (STEP_SHIFT, TILES_PER_METRE, cross_section, ground_strip,
                                       upper_envelope)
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


def top_and_skirt(strip):
    """The strip's quads facing up (its top) and the others (its skirt), as masks."""
    corners = strip.vertices[strip.quads]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 3] - corners[:, 0])
    return normal[:, 2] > 0, np.abs(normal[:, 2]) < 1e-12


def test_the_ground_strip_spans_the_range_on_the_terrain_and_stands_below_it():
    terrain = np.array([[-10.0, 0.0], [0.0, 1.0], [10.0, 0.0]])
    strip = ground_strip(terrain, (-5.0, 5.0), size=0.5, metre=1.0)
    top, skirt = top_and_skirt(strip)
    assert np.all(top | skirt)
    above = strip.vertices[np.unique(strip.quads[top])]
    assert above[:, 0].min() == pytest.approx(-5.0) and above[:, 0].max() == pytest.approx(5.0)
    assert np.allclose(above[:, 2], np.interp(above[:, 0], terrain[:, 0], terrain[:, 1]))
    assert np.any(np.isclose(above[:, 0], 0.0) & np.isclose(above[:, 2], 1.0))   # the peak kept
    assert above[:, 1].min() == pytest.approx(-1.0) and above[:, 1].max() == pytest.approx(1.0)
    below = strip.vertices[np.unique(strip.quads[skirt])]
    assert below[:, 2].min() == pytest.approx(0.5 - 0.5)    # half a metre below its lowest
    assert np.allclose(below[:, 1], -1.0)                   # the skirt is the front face
    assert strip.quads.max() == len(strip.vertices) - 1 == len(np.unique(strip.quads)) - 1
    # A big creature gets a deeper strip.
    big = ground_strip(terrain, (-5.0, 5.0), size=3.0, metre=1.0)
    assert big.vertices[:, 1].min() == pytest.approx(-3.0)
    assert big.vertices[:, 2].min() == pytest.approx(0.5 - 3.0)


@pytest.mark.parametrize("metre", [1.0, 100.0])          # a scene in metres, in centimetres
def test_the_ground_is_a_checkerboard_of_metres_of_tiles_a_tenth_as_big(metre):
    terrain = np.array([[-20.0, 0.3], [0.0, 0.0], [0.25, 0.1], [20.0, -0.2]]) * metre
    strip = ground_strip(terrain, (-2.37 * metre, 3.61 * metre), size=0.4 * metre, metre=metre)
    top, _ = top_and_skirt(strip)
    corners = strip.vertices[strip.quads[top]]
    # Every top quad lies within one tile, and takes the shade of where it is.
    low, high = corners.min(axis=1) / metre, corners.max(axis=1) / metre
    tile = 1.0 / TILES_PER_METRE
    assert np.all(np.floor(low[:, :2] / tile + 1e-9) == np.floor(high[:, :2] / tile - 1e-9))
    centre = 0.5 * (low + high)
    metres = np.floor(centre[:, 0]) + np.floor(centre[:, 1])
    tiles = np.floor(centre[:, 0] / tile) + np.floor(centre[:, 1] / tile)
    assert np.array_equal(strip.shades[top], 2 * (metres % 2) + tiles % 2)
    # Along x, in the row just in front of the drawing plane, the dark and light metres take
    # turns at every whole metre, and within each the tiles alternate.
    row = (centre[:, 1] > -tile) & (centre[:, 1] < 0)
    order = np.argsort(centre[row, 0])
    x, shade = centre[row, 0][order], strip.shades[top][row][order]
    for m in range(-2, 3):
        inside = (x > m) & (x < m + 1)
        assert set(shade[inside] // 2) == {(m + 1) % 2}        # y in [-1, 0): floor(y) = -1
        # A terrain point may cut a tile in two quads; tile by tile, they alternate.
        tiles_here, first = np.unique(np.floor(x[inside] / tile), return_index=True)
        assert len(tiles_here) == TILES_PER_METRE
        assert np.all(np.diff(shade[inside][first] % 2) != 0)


def test_checks_are_cut_where_they_meet_a_terrain_point_without_slivers():
    terrain = np.array([[-10.0, 0.0], [0.3, 0.2], [0.3 + 1e-12, 0.2], [10.0, 0.0]])
    strip = ground_strip(terrain, (-1.0, 1.0), size=0.5, metre=1.0)
    xs = np.unique(strip.vertices[:, 0])
    assert np.diff(xs).min() > 1e-6

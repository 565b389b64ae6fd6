"""The ground of a bake: a mesh's profile in the creature's drawing plane, and the strip of
ground a bake shows under the walked stretch.

A ground object is a mesh (a curve as its mesh) in the creature's local space; where it crosses
the drawing plane (local y = 0) it leaves segments, and the ground is the highest of them at
every x: their upper envelope, a polyline with increasing x as terrain.Terrain needs.
"""

from __future__ import annotations

import numpy as np

from .bake_space import to_local

SAME_X = 1e-9
"""metres: ground profile points closer than this along x are one."""
STEP_SHIFT = 1e-3
"""Where a ground profile jumps, its lower side's point moves this share of its segment along,
so that x keeps increasing."""


def cross_section(points, edges, triangles):
    """Where a mesh crosses the plane y = 0, as segments from a to b, each (N, 2) of (x, z):
    the cuts of its triangles with vertices on both sides, and its edges lying in the plane (a
    curve drawn in it, a face's border). `points` (V, 3), `edges` (E, 2) and `triangles` (T, 3)
    vertex indices."""
    points = np.asarray(points, dtype=np.float64)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    # Vertices within rounding of the plane lie in it: taken to the creature's frame, a curve
    # drawn in the plane is seldom exactly in it.
    near = 1e-6 * max(1.0, float(np.abs(points).max(initial=0.0)))
    side = (np.sign(points[:, 1]) * (np.abs(points[:, 1]) > near)).astype(np.int8)
    xz = points[:, [0, 2]]
    # A triangle's own edges too: a quad the plane cuts along its diagonal is two triangles,
    # each with only an edge in the plane, and that diagonal is no edge of the mesh.
    edges = np.concatenate([edges, triangles[:, [0, 1]], triangles[:, [1, 2]],
                            triangles[:, [2, 0]]])
    lying = edges[(side[edges] == 0).all(axis=1)]
    sides = side[triangles]
    cut = triangles[(sides.min(axis=1) < 0) & (sides.max(axis=1) > 0)]
    # Each such triangle meets the plane in two points: at a vertex in it, or where an edge with
    # its ends on both sides crosses it. Each edge is taken from its lower vertex index, so that
    # the two triangles sharing it get the very same point.
    after = np.roll(cut, -1, axis=1)
    lo, hi = np.minimum(cut, after), np.maximum(cut, after)
    crosses = side[lo] * side[hi] < 0
    y_lo = points[lo, 1]
    t = y_lo / np.where(crosses, y_lo - points[hi, 1], 1.0)
    candidates = np.concatenate([xz[cut], xz[lo] + t[..., None] * (xz[hi] - xz[lo])], axis=1)
    valid = np.concatenate([side[cut] == 0, crosses], axis=1)
    rows = np.arange(len(cut))
    first, last = valid.argmax(axis=1), valid.shape[1] - 1 - valid[:, ::-1].argmax(axis=1)
    return (np.concatenate([xz[lying[:, 0]], candidates[rows, first]]),
            np.concatenate([xz[lying[:, 1]], candidates[rows, last]]))


def upper_envelope(a, b):
    """The highest of the segments from a to b ((N, 2) of (x, z)) at every x they cover, as a
    polyline with increasing x; segments with no width (walls seen edge-on) cover none. Where
    the highest jumps (one surface ending above another), both heights are kept, the lower
    STEP_SHIFT of its segment away."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    swap = (a[:, 0] > b[:, 0])[:, None]
    a, b = np.where(swap, b, a), np.where(swap, a, b)
    wide = b[:, 0] > a[:, 0]
    a, b = a[wide], b[wide]
    if not len(a):
        return np.empty((0, 2))
    slope = (b[:, 1] - a[:, 1]) / (b[:, 0] - a[:, 0])
    xs = np.unique(np.concatenate([a[:, 0], b[:, 0]]))
    while True:
        # Every (segment, interval between consecutive xs it spans) pair, and the segment's
        # heights at the interval's ends.
        first = np.searchsorted(xs, a[:, 0])
        span = np.searchsorted(xs, b[:, 0]) - first
        seg = np.repeat(np.arange(len(a)), span)
        interval = np.arange(len(seg)) - np.repeat(np.cumsum(span) - span - first, span)
        left = a[seg, 1] + slope[seg] * (xs[interval] - a[seg, 0])
        right = a[seg, 1] + slope[seg] * (xs[interval + 1] - a[seg, 0])
        # Per interval, the highest at its left end (on a tie, the one rising more) and at its
        # right end: last of each interval's run.
        by_left = np.lexsort((right, left, interval))
        by_right = np.lexsort((left, right, interval))
        ends = np.flatnonzero(np.diff(interval[by_left], append=-1))
        top_left, top_right = by_left[ends], by_right[ends]
        k = interval[top_left]
        # Two segments on top at the two ends cross in between, where the envelope bends: a
        # new x, until every interval has one segment on top.
        above = left[top_left] - left[top_right]
        below = right[top_left] - right[top_right]
        bends = above - below > 0
        x = xs[k] + above / np.where(bends, above - below, 1.0) * (xs[k + 1] - xs[k])
        new = x[bends & (x > xs[k] + SAME_X) & (x < xs[k + 1] - SAME_X)]
        if not len(new):
            break
        xs = np.union1d(xs, new)
    x0, x1, z0, z1 = xs[k], xs[k + 1], left[top_left], right[top_right]
    shift = STEP_SHIFT * (x1 - x0)
    joined = k[1:] == k[:-1] + 1
    down = np.concatenate([[False], joined & (z1[:-1] > z0[1:] + SAME_X)])
    up = np.concatenate([joined & (z0[1:] > z1[:-1] + SAME_X), [False]])
    starts = np.column_stack([x0 + down * shift, z0 + down * STEP_SHIFT * (z1 - z0)])
    ends = np.column_stack([x1 - up * shift, z1 - up * STEP_SHIFT * (z1 - z0)])
    points = np.stack([starts, ends], axis=1).reshape(-1, 2)
    return points[np.concatenate([[True], np.diff(points[:, 0]) > SAME_X])]


def ground_strip(terrain_points, x_range, size: float, metre: float):
    """A solid-looking strip of the terrain (K, 2) over `x_range` (low, high), as vertices
    (V, 3) in the creature's local space and quads (Q, 4) of vertex indices: the top surface
    max(1 m, size) deep on each side of the drawing plane, and a skirt down to max(0.5 m, size)
    below its lowest point. `size` and `metre` in Blender units (see bake_space)."""
    terrain_points = np.asarray(terrain_points, dtype=np.float64)
    low, high = x_range
    inside = terrain_points[(terrain_points[:, 0] > low) & (terrain_points[:, 0] < high)]
    ends = np.column_stack([[low, high], np.interp([low, high], terrain_points[:, 0],
                                                   terrain_points[:, 1])])
    profile = np.vstack([ends[:1], inside, ends[1:]])
    k = len(profile)
    half_depth, bottom = max(metre, size), profile[:, 1].min() - max(0.5 * metre, size)
    front = to_local(profile, -half_depth)
    back = to_local(profile, half_depth)
    base = front.copy()
    base[:, 2] = bottom
    a = np.arange(k - 1)
    top = np.column_stack([a, a + 1, k + a + 1, k + a])
    skirt = np.column_stack([2 * k + a, 2 * k + a + 1, a + 1, a])
    return np.vstack([front, back, base]), np.vstack([top, skirt])

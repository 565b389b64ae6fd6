"""Continuous point-vs-terrain collision (paper §3.1, eq. 4 with the ground's segment at rest):
where a moving point first meets the ground during a step, for the whole population at once.

The counterpart of selfcontact.py for the ground; physics.step calls it after integrating."""

from __future__ import annotations

import numpy as np

from .terrain import TerrainBatch


_ZERO, _ONE = np.array(0.0), np.array(1.0)


_EPS = 1e-9
"""Tolerance of the hit test in t and u, so that rounding never lets a point slip through the
ground at its surface or between two segments."""
_TINY = np.array(1e-30)
"""D × E below this is a point that does not move across the segment."""
_LOW, _U_HIGH = np.array(-_EPS), np.array(1.0 + _EPS)
"""Bounds of a hit: t in [-ε, 1], u in [-ε, 1 + ε]."""
_NAN, _INF = np.array(np.nan), np.array(np.inf)
ON_SURFACE = 1e-9
"""metres: a point this close below a ground segment's line starts its step on it."""
_BELOW_SURFACE = np.array(-ON_SURFACE)
_TINY_SPEED = np.array(1e-300)
"""m/s: floors a speed divided by."""


def collide_terrain(old, new, free, plan, ground: TerrainBatch):
    """Continuous point-vs-terrain test (eq. 4 with the line at rest) of the flat (4, N·P) motions
    from `old` to `new`: the flat indices of the points that hit, their new motion (4, H): where
    they hit, at rest, the ground's unit normals there (2, H) and the share of the step at which
    each hit (H,); None if none did. `plan` is
    the step's physics.StepPlan (its population size `n` and `individual_of_point`)."""
    lo = np.minimum(old[:2], new[:2])
    lo_x, lo_y = lo[0], lo[1]
    cell = ground.flat_cell_of_points(lo_x, lo_x.size // plan.n)
    # §3.1 bounding boxes: while no point moves further than `reach`, the highest ground in the
    # cells next to a motion's start bounds the ground under it, and the scanned segments cover
    # it. A faster step tests every free point and catches the fastest ones below (far).
    fast = np.maximum.reduce(np.abs(new[0] - old[0])) >= ground.reach
    maybe = free if fast else free & (lo_y <= ground.cell_top_near.take(cell))
    cand = maybe.nonzero()[0]
    n_cand = cand.size
    if n_cand == 0:
        return None
    # Flat arrays of length K = C·S, candidate-major: the scanned segments of each candidate side
    # by side. (Same-shaped flat operands keep every numpy call on its cheapest path.)
    n_scan = len(ground.scan)
    scan, starts = ground.scan_of_points(n_cand)
    point = cand.repeat(n_scan)
    seg = ground.first_segment.take(cell.take(point)) + scan
    g = ground.segments.take(seg, axis=1)      # (10, K), see TerrainBatch.segments
    p = old[:2].take(point, axis=1)
    d = new[:2].take(point, axis=1) - p
    w = p - g[:2]
    wx, wy = w[0], w[1]
    ex, ey = g[4], g[5]
    dx, dy = d[0], d[1]
    # Eq. 4 with A' = A, B' = B is linear: P + D t = A + E u. Cross with E and with D:
    # t = (E × W) / (D × E), u = (D × W) / (D × E); approaching from above means D × E > 0,
    # and any other D × E becomes NaN, which fails every bound.
    cross = dx * ey - ex * dy
    den = np.where(cross > _TINY, cross, _NAN)
    t = (ex * wy - ey * wx) / den
    u = (dx * wy - dy * wx) / den
    # A start within ON_SURFACE below the segment's line is on it (a point let go where it was
    # held lies a rounding below): moving nearly along the ground, its t falls far below -ε, and
    # it would slip in.
    on_surface = g[8] * wx + g[9] * wy >= _BELOW_SURFACE
    t = np.where((t < _LOW) & on_surface, _ZERO, t)
    # min(t, u) >= -ε is t >= -ε and u >= -ε, NaN failing both.
    hit = (np.minimum(t, u) >= _LOW) & (t <= _ONE) & (u <= _U_HIGH)
    first_hit = np.where(hit, t, _INF).reshape(n_cand, n_scan).argmin(axis=1)
    pick_all = first_hit + starts
    rows = hit.take(pick_all).nonzero()[0]
    pick = pick_all.take(rows)
    ground_at = g.take(pick, axis=1)
    u_hit = np.minimum(np.maximum(u.take(pick), _ZERO), _ONE)
    # Positions A + E u and velocities 0 (4, H).
    idx, at, normal = cand.take(rows), ground_at[:4] + ground_at[4:8] * u_hit, ground_at[8:]
    hit_t = t.take(pick)
    if fast:
        # A point that moved past the scanned segments and ends below the ground is put back on
        # it, straight up: rare (faster than 45 m/s sideways), but the ground must hold at any
        # speed.
        q = new[:2].take(cand, axis=1)
        d = d[:, ::n_scan]      # each candidate's motion, from its first scanned segment's row
        missed = np.ones(len(cand), dtype=bool)
        missed[rows] = False
        far = np.flatnonzero(missed & (np.abs(d[0]) >= ground.reach))
        if far.size:
            who = plan.individual_of_point[cand[far]]
            end = ground.segment_under(q[0, far], who)
            ground_y = ground.height_on(end, q[0, far])
            below = q[1, far] < ground_y
            end = end[below]
            idx = np.concatenate([idx, cand[far[below]]])
            zero = np.zeros(len(end))
            at = np.concatenate([at, np.stack([q[0, far[below]], ground_y[below], zero, zero])],
                                axis=1)
            normal = np.concatenate([normal, ground.segments[8:, end]], axis=1)
            hit_t = np.concatenate([hit_t, np.ones(len(end))])     # put back at the step's end
    if idx.size == 0:
        return None
    return idx, at, normal, hit_t


def slide(velocity, at, normal, hit_t, friction, dt, ground: TerrainBatch, individual):
    """Coulomb's kinetic friction at the hits of collide_terrain (the paper's hits stop dead):
    a hit's velocity `velocity` (2, H) m/s keeps its part along the ground less `friction` (μ)
    times the part into the ground it loses; a hit that keeps some slides on from where it hit
    (`at`, (4, H)) for the rest of the step `dt`, and one that keeps none stops there, to be held.
    `normal` (2, H) and `hit_t` (H,) are the ground's normals and the share of the step at the
    hits, `individual` (H,) whose ground each is on. Returns the hits' new motion (4, H) and
    which of them stopped (H,) bool. A slide goes along the segment it hit; past that segment's
    end, over a hollow, it would end below the next one, and is put on the ground straight up."""
    vx, vy = velocity[0], velocity[1]
    nx, ny = normal[0], normal[1]
    into = vx * nx + vy * ny
    side_x, side_y = vx - into * nx, vy - into * ny
    speed = np.sqrt(side_x * side_x + side_y * side_y)
    lost = friction * np.maximum(-into, _ZERO)
    slides = speed > lost
    kept = _ONE - lost / np.maximum(speed, _TINY_SPEED)
    new = at.copy()
    new[2], new[3] = np.where(slides, side_x * kept, _ZERO), np.where(slides, side_y * kept, _ZERO)
    rest = dt * (_ONE - np.minimum(np.maximum(hit_t, _ZERO), _ONE))
    on = slides.nonzero()[0]
    if on.size:
        x = at[0, on] + new[2, on] * rest[on]
        y = at[1, on] + new[3, on] * rest[on]
        under = ground.segment_under(x, individual[on])
        new[0, on], new[1, on] = x, np.maximum(y, ground.height_on(under, x))
    return new, ~slides

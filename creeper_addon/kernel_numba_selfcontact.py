"""Points against the body's own lines (selfcontact.py), compiled for one individual of a batch.

The same equations in the same order as selfcontact.py, whose docstrings say what they mean. Where
numpy assigns through an index array (a[idx] = ..., a[idx] += ...) it evaluates the whole right-hand
side first, and a repeated index keeps the last write: the loops below do the same, in phases.
"""

from __future__ import annotations

import math

from .kernel_numba_math import inline, maximum, minimum, uncounted, uncounted_inline
from .selfcontact import CONTACT_RIGIDITY, RELEASE_GAP

_EPS = 1e-9


@uncounted_inline
def hold(n, old, impulse, inv_mass, side, contact_line, contact_u, line_i, line_j, dt,
         released_from, buffers):
    """selfcontact.contact_forces and what step does with them: add the impulses that hold every
    stuck point on its line, and let go (contact_line -1) of those whose hold would pull;
    released_from[p] is then the line point p let go of, -1 for none."""
    n_points = old.shape[1]
    sums = buffers[0]       # the three bincounts, per component
    sums[:] = 0.0
    for p in range(n_points):
        released_from[p] = -1
        line = contact_line[n, p]
        if line < 0:
            continue
        a, b = line_i[line], line_j[line]
        wb = contact_u[n, p]
        wa = 1.0 - wb
        k = inv_mass[p] + wa * wa * inv_mass[a] + wb * wb * inv_mass[b]
        k = k if k > 0 else math.inf
        fx = -CONTACT_RIGIDITY * ((old[0, p] - (wa * old[0, a] + wb * old[0, b]))
                                  + (old[2, p] - (wa * old[2, a] + wb * old[2, b])) * dt) \
            / (dt * dt) / k
        fy = -CONTACT_RIGIDITY * ((old[1, p] - (wa * old[1, a] + wb * old[1, b]))
                                  + (old[3, p] - (wa * old[3, a] + wb * old[3, b])) * dt) \
            / (dt * dt) / k
        pressing = fx * side[0, n, p] + fy * side[1, n, p] >= 0
        if not pressing:
            fx, fy = fx * 0.0, fy * 0.0
            released_from[p] = line
            contact_line[n, p] = -1
        sums[0, 0, p] += fx
        sums[0, 1, p] += fy
        sums[1, 0, a] += fx * wa
        sums[1, 1, a] += fy * wa
        sums[2, 0, b] += fx * wb
        sums[2, 1, b] += fy * wb
    for p in range(n_points):
        for c in range(2):
            impulse[c, p] += (sums[0, c, p] - sums[1, c, p] - sums[2, c, p]) * dt


@uncounted_inline
def let_go_and_collide(n, old, motion, inv_mass, free, side, contact_line, contact_u, line_i,
                       line_j, pairs, released_from, buffers):
    """selfcontact.release, then selfcontact.collide for the eligible points, on the stepped
    motion of individual n (in place)."""
    n_points = old.shape[1]
    put = buffers[1]
    for p in range(n_points):
        line = released_from[p]
        if line >= 0:
            u = contact_u[n, p]
            a, b = line_i[line], line_j[line]
            for c in range(2):
                put[c, p] = ((1.0 - u) * motion[c, n, a] + u * motion[c, n, b]
                             + RELEASE_GAP * side[c, n, p])
    for p in range(n_points):
        if released_from[p] >= 0:
            motion[0, n, p], motion[1, n, p] = put[0, p], put[1, p]
    _collide(n, old, motion, inv_mass, free, side, contact_line, contact_u, line_i, line_j,
             pairs, released_from, buffers)


@uncounted
def _collide(n, old, motion, inv_mass, free, side, contact_line, contact_u, line_i, line_j,
             pairs, released_from, buffers):
    # Called, not inlined: inlining this one costs a fifth of the kernel's compile for 3% of the
    # speed with self-collision on (and none without).
    n_points, n_lines = old.shape[1], line_i.size
    _, new, impulse, best, line_box, meets = buffers
    best_t, best_u, best_c0, best_line = best[0], best[1], best[2], best[3]
    best_t[:] = math.inf
    best_line[:] = -1.0
    # The box each line's ends sweep this step (rows: low x, high x, low y, high y), once per
    # line, not once per pair; then each point's pairs in their order (point by point, the
    # lines in order, as np.nonzero lists them), the boxes compared in SIMD first: the pairs'
    # broad phase took most of a self-colliding step.
    for line in range(n_lines):
        a, b = line_i[line], line_j[line]
        for c in range(2):
            a0, a1, b0, b1 = old[c, a], motion[c, n, a], old[c, b], motion[c, n, b]
            line_box[2 * c, line] = minimum(minimum(a0, a1), minimum(b0, b1))
            line_box[2 * c + 1, line] = maximum(maximum(a0, a1), maximum(b0, b1))
    for p in range(n_points):
        if not (free[p] and contact_line[n, p] < 0 and released_from[p] < 0):
            continue
        low_x, high_x = minimum(old[0, p], motion[0, n, p]), maximum(old[0, p], motion[0, n, p])
        low_y, high_y = minimum(old[1, p], motion[1, n, p]), maximum(old[1, p], motion[1, n, p])
        for line in range(n_lines):
            meets[line] = (pairs[p, line] & (low_x <= line_box[1, line])
                           & (high_x >= line_box[0, line]) & (low_y <= line_box[3, line])
                           & (high_y >= line_box[2, line]))
        for line in range(n_lines):
            if meets[line]:
                _narrow(n, p, line, old, motion, line_i, line_j, best_t, best_u, best_c0,
                        best_line)
    # Inelastic, infinite friction (selfcontact.collide), each assignment in its phase.
    for p in range(n_points):
        line = int(best_line[p])
        if line >= 0:
            u = min(max(best_u[p], 0.0), 1.0)
            best_u[p] = u
            a, b = line_i[line], line_j[line]
            for c in range(2):
                new[c, p] = (1.0 - u) * motion[c, n, a] + u * motion[c, n, b]
    for p in range(n_points):
        line = int(best_line[p])
        if line >= 0:
            motion[0, n, p], motion[1, n, p] = new[0, p], new[1, p]
            u = best_u[p]
            a, b = line_i[line], line_j[line]
            k = inv_mass[p] + (1.0 - u) * (1.0 - u) * inv_mass[a] + u * u * inv_mass[b]
            k = k if k > 0 else math.inf
            for c in range(2):
                rel = motion[2 + c, n, p] - ((1.0 - u) * motion[2 + c, n, a]
                                             + u * motion[2 + c, n, b])
                impulse[c, p] = rel / k
    for p in range(n_points):
        if best_line[p] >= 0.0:
            for c in range(2):
                new[c, p] = motion[2 + c, n, p] - inv_mass[p] * impulse[c, p]
    for p in range(n_points):
        if best_line[p] >= 0.0:
            motion[2, n, p], motion[3, n, p] = new[0, p], new[1, p]
    for end in range(2):
        for p in range(n_points):
            line = int(best_line[p])
            if line >= 0:
                q = line_i[line] if end == 0 else line_j[line]
                share = 1.0 - best_u[p] if end == 0 else best_u[p]
                for c in range(2):
                    new[c, p] = motion[2 + c, n, q] + share * inv_mass[q] * impulse[c, p]
        for p in range(n_points):
            line = int(best_line[p])
            if line >= 0:
                q = line_i[line] if end == 0 else line_j[line]
                motion[2, n, q], motion[3, n, q] = new[0, p], new[1, p]
    for p in range(n_points):
        line = int(best_line[p])
        if line >= 0:
            a, b = line_i[line], line_j[line]
            sign = 1.0 if best_c0[p] > 0 else -1.0
            nx = (motion[1, n, b] - motion[1, n, a]) * sign
            ny = -(motion[0, n, b] - motion[0, n, a]) * sign
            norm = maximum(math.sqrt(nx * nx + ny * ny), 1e-300)
            side[0, n, p], side[1, n, p] = nx / norm, ny / norm
            contact_line[n, p] = line
            contact_u[n, p] = best_u[p]


@inline
def _narrow(n, p, line, old, motion, line_i, line_j, best_t, best_u, best_c0, best_line):
    """Point p against line `line`: its first hit this step, if before the best so far."""
    a, b = line_i[line], line_j[line]
    wx, wy = old[0, p] - old[0, a], old[1, p] - old[1, a]
    ex, ey = old[0, b] - old[0, a], old[1, b] - old[1, a]
    dwx = (motion[0, n, p] - old[0, p]) - (motion[0, n, a] - old[0, a])
    dwy = (motion[1, n, p] - old[1, p]) - (motion[1, n, a] - old[1, a])
    dex = (motion[0, n, b] - old[0, b]) - (motion[0, n, a] - old[0, a])
    dey = (motion[1, n, b] - old[1, b]) - (motion[1, n, a] - old[1, a])
    # Eq. 4: cross(W + Dw t, E + De t) = 0, a quadratic in t.
    c0 = wx * ey - wy * ex
    c1 = (wx * dey - wy * dex) + (dwx * ey - dwy * ex)
    c2 = dwx * dey - dwy * dex
    t = first_root(c0, c1, c2)
    wtx, wty = wx + dwx * t, wy + dwy * t
    etx, ety = ex + dex * t, ey + dey * t
    u = (wtx * etx + wty * ety) / maximum(etx * etx + ety * ety, 1e-300)
    if c0 != 0 and t <= 1 and u >= -_EPS and u <= 1 + _EPS and t < best_t[p]:
        best_t[p], best_u[p], best_c0[p], best_line[p] = t, u, c0, float(line)


@inline
def first_root(c0, c1, c2):
    """selfcontact._first_root: the smallest root in [0, 1] of c0 + c1 t + c2 t², or 2."""
    linear = abs(c2) <= 1e-12 * (abs(c1) + abs(c0) + 1e-300)
    disc = c1 * c1 - 4 * c2 * c0
    root = math.sqrt(maximum(disc, 0.0))
    q = -0.5 * (c1 + (root if c1 >= 0 else -root))
    best = 2.0
    if linear:
        if c1 != 0:
            best = _in_unit(-c0 / c1, best)
    elif disc >= 0:
        if c2 != 0:
            best = _in_unit(q / c2, best)
        if q != 0:
            best = _in_unit(c0 / q, best)
    return best


@inline
def _in_unit(t, best):
    return t if (0 <= t <= 1 and t < best) else best

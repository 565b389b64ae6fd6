"""The body's measures in the compiled backend: its centre of mass, its tilt (simulate.tilt, which
the fall watch reads) and style.StyleWatch.look's sample of the style measures, for one individual,
each added as numpy adds it, so that they equal the numpy backend's bit for bit.

The running sums are rows of the StyleWatch's own arrays (see kernel_numba.rollout), so that
StyleWatch.result finishes them as it does on numpy. `style` is the tuple (tilt_sum (N,),
tilt_max (N,), closure_sum (L, N), jerk_sum (N,), lags (L,), warm-up s, h³); `work` holds one
individual's ring of poses (R, P, 2), its last four centres (4, 2), a row for the squares of a
closure (2P), the counts (count, steady, jerk count) and the closure counts per lag (L,).
"""

from __future__ import annotations

import math

from .kernel_numba_math import jit, maximum, pairwise_sum, uncounted


@jit
def centre_of_mass(n, motion, c, mass, mass_total, weighted):
    """Coordinate c (0: x, 1: y) of individual n's centre of mass, a row sum as numpy's."""
    for p in range(mass.size):
        weighted[p] = motion[c, n, p] * mass[p]
    return pairwise_sum(weighted, 0, mass.size) / mass_total


@jit
def tilt(n, motion, mass, mass_total, drawn, weighted):
    """simulate.tilt for individual n, its row sums added as numpy adds them."""
    n_points = mass.size
    mean_x = centre_of_mass(n, motion, 0, mass, mass_total, weighted)
    mean_y = centre_of_mass(n, motion, 1, mass, mass_total, weighted)
    for p in range(n_points):
        rx, ry = motion[0, n, p] - mean_x, motion[1, n, p] - mean_y
        weighted[p] = (drawn[p, 0] * ry - drawn[p, 1] * rx) * mass[p]
    across = pairwise_sum(weighted, 0, n_points)
    for p in range(n_points):
        rx, ry = motion[0, n, p] - mean_x, motion[1, n, p] - mean_y
        weighted[p] = (drawn[p, 0] * rx + drawn[p, 1] * ry) * mass[p]
    along = pairwise_sum(weighted, 0, n_points)
    return math.atan2(across, along)


@uncounted
def start(work):
    """A new individual's watch: nothing sampled yet."""
    counts, lag_count = work[3], work[4]
    for k in range(counts.size):
        counts[k] = 0
    for k in range(lag_count.size):
        lag_count[k] = 0.0


@uncounted
def look(n, motion, mass, mass_total, drawn, weighted, time_s, style, work):
    """StyleWatch.look's sample of individual n at time_s (s), on a sampled control step."""
    tilt_sum, tilt_max, closure_sum, jerk_sum, lags, warmup, h3 = style
    poses, centres, squares, counts, lag_count = work
    angle = abs(tilt(n, motion, mass, mass_total, drawn, weighted))
    tilt_sum[n] += angle
    tilt_max[n] = maximum(tilt_max[n], angle)
    counts[0] += 1
    if time_s < warmup:
        return
    cx = centre_of_mass(n, motion, 0, mass, mass_total, weighted)
    cy = centre_of_mass(n, motion, 1, mass, mass_total, weighted)
    k, ring, n_points = counts[1], poses.shape[0], mass.size
    for m in range(lags.size):
        if lags[m] > k:
            continue
        past = (k - lags[m]) % ring
        for p in range(n_points):     # (P, 2) squares in their order, summed as numpy sums them
            dx = (motion[0, n, p] - cx) - poses[past, p, 0]
            dy = (motion[1, n, p] - cy) - poses[past, p, 1]
            squares[2 * p], squares[2 * p + 1] = dx * dx, dy * dy
        closure_sum[m, n] += pairwise_sum(squares, 0, 2 * n_points)
        lag_count[m] += 1.0
    for p in range(n_points):
        poses[k % ring, p, 0] = motion[0, n, p] - cx
        poses[k % ring, p, 1] = motion[1, n, p] - cy
    centres[k % 4, 0], centres[k % 4, 1] = cx, cy
    if k >= 3:
        jerk2 = 0.0
        for c in range(2):
            jerk = (centres[k % 4, c] - 3 * centres[(k - 1) % 4, c]
                    + 3 * centres[(k - 2) % 4, c] - centres[(k - 3) % 4, c]) / h3
            jerk2 += jerk * jerk
        jerk_sum[n] += jerk2
        counts[2] += 1
    counts[1] = k + 1

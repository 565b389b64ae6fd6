"""One physics step of one individual, compiled with numba: physics.step's equations in its order.

Every function here mirrors a part of physics.py (or selfcontact.py, ground_contact.py) operation
for operation, so that the compiled backend's trajectories equal the numpy reference's: the same
products and sums in the same order, line forces added into points in line order (as np.add.at
does), numpy's NaN rules for min and max. Nothing is fused or reordered (no fastmath: LLVM
contracts no multiply-add without it).

The arrays of one individual `n` are rows of the batch's arrays (see kernel_numba.rollout):
motion (4, N, P) x, y, vx, vy; target (N, L); contact (N, P); normal (2, N, P); contact_line (N, P);
contact_u (N, P). `phys` and `ground` are tuples of the plan's constants (see kernel_numba).
"""

from __future__ import annotations

import math

from . import kernel_numba_selfcontact as selfcontact
from .ground_contact import ON_SURFACE
from .kernel_numba_math import inline, maximum, minimum, uncounted_inline

_NONZERO = 1e-300
_EPS = 1e-9
_TINY = 1e-30
_INF = math.inf


@inline
def line_share(share_all, both_free, w_free):
    """physics.line_share: 1 / Σ w over the ends that may move (`w_free`); a line with no end
    that may move pulls as if both were free (`share_all`, that division made once)."""
    if both_free or not w_free > 0.0:
        return share_all
    return 1.0 / maximum(w_free, _NONZERO)


@inline
def still_held(held, impulse_x, impulse_y, normal_x, normal_y, friction):
    """§3.3 contact release (physics.ground_contacts_kept): a held point stays held while the
    net impulse on it (gravity, every line, held ones too, and body contacts) does not pull it
    off the ground, along the ground's normal; with a finite friction μ, also while its part
    along the ground is within μ times its press."""
    press = impulse_x * normal_x + impulse_y * normal_y
    kept = held and press <= 0.0
    if friction == _INF or not kept:
        return kept
    side_x, side_y = impulse_x - press * normal_x, impulse_y - press * normal_y
    bound = friction * press
    return side_x * side_x + side_y * side_y <= bound * bound


@uncounted_inline
def step(n, motion, target, contact, normal, contact_line, contact_u, phys, ground, self_pairs,
         scratch):
    """Advance individual n by one time step in place: eqs. 1-3, then collisions and contacts."""
    (line_i, line_j, movable, body_inv_mass, share_all, gravity_y, gain, error_high, brake_gain,
     velocity_kept, dt, half_dt, turn_limit2, self_collision, friction) = phys
    old, impulse, inv_mass, free, f, released_from, contact_scratch = scratch
    n_points, n_lines = movable.size, line_i.size
    for p in range(n_points):
        for c in range(4):
            old[c, p] = motion[c, n, p]
        free[p] = movable[p] and not contact[n, p]
        inv_mass[p] = body_inv_mass[p] * (1.0 if free[p] else 0.0)
        impulse[0, p] = 0.0
        impulse[1, p] = gravity_y[p]
    # Eq. 3 per line, as impulses (force × dt), and the turn brake, in two passes: each line's
    # ends gathered, with its share and its brake (rare, so a branch: f[2:8]); then the forces in
    # a loop without gathers or branches, which LLVM runs four lines at a time in SIMD (the same
    # IEEE operations, so the same bits), where a line's sqrt and divisions waited for the last.
    for k in range(n_lines):
        i, j = line_i[k], line_j[k]
        dx, dy = old[0, j] - old[0, i], old[1, j] - old[1, i]
        dvx, dvy = old[2, j] - old[2, i], old[3, j] - old[3, i]
        length2 = dx * dx + dy * dy
        spin2 = dvx * dvx + dvy * dvy
        share = line_share(share_all[k], free[i] and free[j], inv_mass[i] + inv_mass[j])
        limit2 = turn_limit2 * length2
        scale = -1.0            # no brake (a brake's scale is >= 0 or NaN)
        if spin2 > limit2:
            brake = maximum(1.0 - math.sqrt(limit2 / maximum(spin2, _NONZERO)), 0.0)
            scale = brake * brake_gain[k] * share
        f[2, k], f[3, k], f[4, k], f[5, k] = dx, dy, dvx, dvy
        f[6, k], f[7, k], f[8, k] = length2, share, scale
    for k in range(n_lines):
        dx, dy, dvx, dvy, scale = f[2, k], f[3, k], f[4, k], f[5, k], f[8, k]
        length = math.sqrt(f[6, k])
        ux, uy = dx / (length + _NONZERO), dy / (length + _NONZERO)
        rate = dvx * ux + dvy * uy
        error = minimum(maximum(target[n, k] - length, -error_high[k]), error_high[k])
        force = gain[k] * (error - rate * dt) * f[7, k]
        fx, fy = force * ux, force * uy
        braked = scale != -1.0
        f[0, k] = fx - dvx * scale if braked else fx
        f[1, k] = fy - dvy * scale if braked else fy
    # A line pulls its first end towards the second (-f) and the second towards the first (+f).
    for k in range(n_lines):
        i = line_i[k]
        impulse[0, i] -= f[0, k]
        impulse[1, i] -= f[1, k]
    for k in range(n_lines):
        j = line_j[k]
        impulse[0, j] += f[0, k]
        impulse[1, j] += f[1, k]
    if self_collision:
        selfcontact.hold(n, old, impulse, inv_mass, normal, contact_line, contact_u, line_i,
                         line_j, dt, released_from, contact_scratch)
    for p in range(n_points):
        contact[n, p] = still_held(contact[n, p], impulse[0, p], impulse[1, p],
                                   normal[0, n, p], normal[1, n, p], friction)
        # Eqs. 1-2 with drag: v' = v + a t, and x + v t + a t²/2 is x + (v + v') t/2.
        for c in range(2):
            v = old[2 + c, p] * velocity_kept + impulse[c, p] * inv_mass[p]
            motion[2 + c, n, p] = v
            motion[c, n, p] = old[c, p] + (old[2 + c, p] + v) * half_dt
    if self_collision:
        selfcontact.let_go_and_collide(n, old, motion, inv_mass, free, normal, contact_line,
                                       contact_u, line_i, line_j, self_pairs, released_from,
                                       contact_scratch)
    for p in range(n_points):
        if free[p]:
            collide_terrain(n, p, old, motion, contact, normal, contact_line, ground, friction,
                            dt)


@inline
def collide_terrain(n, p, old, motion, contact, normal, contact_line, ground, friction, dt):
    """ground_contact.collide_terrain for point p of individual n: its first hit on the scanned
    segments (eq. 4 with the line at rest) puts it there at rest; a point that moved past them
    and ends below the ground is put back on it, straight up. With a finite friction, then
    ground_contact.slide."""
    (xs, ys, first_segment, cell_top_near, segments, x0, inv_cell, n_cells, reach,
     per_cell) = ground
    ox, oy = old[0, p], old[1, p]
    nx, ny = motion[0, n, p], motion[1, n, p]
    lo_x, lo_y = minimum(ox, nx), minimum(oy, ny)
    # TerrainBatch.flat_cell_of_points: the same sum as there, whose rounding depends on n.
    first = float(n * n_cells)
    s = lo_x * inv_cell + (first - x0 * inv_cell)
    s = s if s >= first else first          # fmax, fmin: a NaN lands in the row's first cell
    last = first + (n_cells - 1)
    s = s if s <= last else last
    cell = int(s)
    dx, dy = nx - ox, ny - oy
    far = abs(dx) >= reach
    if not (far or lo_y <= cell_top_near[cell]):
        return
    best_t, best_u, best_seg = _INF, 0.0, -1
    for k in range(per_cell + 1):
        seg = first_segment[cell] + k
        wx, wy = ox - segments[0, seg], oy - segments[1, seg]
        ex, ey = segments[4, seg], segments[5, seg]
        cross = dx * ey - ex * dy
        if cross > _TINY:
            # t = a / cross and u = b / cross. Where a or b is beyond ±2 cross, so is the
            # quotient beyond ±1 however it rounds: no hit, without the two divisions.
            a, b = ex * wy - ey * wx, dx * wy - dy * wx
            # A start within ON_SURFACE below the segment's line is on it: t < -ε becomes 0.
            on_surface = segments[8, seg] * wx + segments[9, seg] * wy >= -ON_SURFACE
            if a > 2.0 * cross or (a < -cross and not on_surface) or b > 2.0 * cross or b < -cross:
                continue
            t, u = a / cross, b / cross
            if t < -_EPS and on_surface:
                t = 0.0
            if t >= -_EPS and u >= -_EPS and t <= 1.0 and u <= 1.0 + _EPS and t < best_t:
                best_t, best_u, best_seg = t, u, seg
    if best_seg >= 0:
        u = minimum(maximum(best_u, 0.0), 1.0)
        _put_on_ground(n, p, motion, contact, normal, contact_line, segments, best_seg,
                       segments[0, best_seg] + segments[4, best_seg] * u,
                       segments[1, best_seg] + segments[5, best_seg] * u, best_t, friction, dt,
                       ground)
    elif far:
        seg, ground_y = _ground_under(n, nx, ground)
        if ny < ground_y:
            _put_on_ground(n, p, motion, contact, normal, contact_line, segments, seg, nx,
                           ground_y, 1.0, friction, dt, ground)


@inline
def _ground_under(n, x, ground):
    """The flat segment under x on individual n's ground and its height there (TerrainBatch's
    cell_of, segment_of and height_on)."""
    xs, ys, first_segment, _, _, x0, inv_cell, n_cells, _, per_cell = ground
    c = minimum(maximum((x - x0) * inv_cell, 0.0), float(n_cells - 1))
    seg = first_segment[int(c) + n * n_cells]
    for _ in range(per_cell - 1):
        if xs[seg + 1] < x:
            seg += 1
    ax, ay, bx, by = xs[seg], ys[seg], xs[seg + 1], ys[seg + 1]
    return seg, ay + (by - ay) * (x - ax) / (bx - ax)


@inline
def _put_on_ground(n, p, motion, contact, normal, contact_line, segments, seg, x, y, t,
                   friction, dt, ground):
    nx, ny = segments[8, seg], segments[9, seg]
    normal[0, n, p], normal[1, n, p] = nx, ny
    contact_line[n, p] = -1         # on the ground now, not on a line
    if friction != _INF:
        # ground_contact.slide: keep the speed along the ground less μ times that lost into it.
        vx, vy = motion[2, n, p], motion[3, n, p]
        into = vx * nx + vy * ny
        side_x, side_y = vx - into * nx, vy - into * ny
        speed = math.sqrt(side_x * side_x + side_y * side_y)
        lost = friction * maximum(-into, 0.0)
        if speed > lost:
            kept = 1.0 - lost / maximum(speed, _NONZERO)
            wx, wy = side_x * kept, side_y * kept
            rest = dt * (1.0 - minimum(maximum(t, 0.0), 1.0))
            sx, sy = x + wx * rest, y + wy * rest
            _, ground_y = _ground_under(n, sx, ground)
            motion[0, n, p], motion[1, n, p] = sx, maximum(sy, ground_y)
            motion[2, n, p], motion[3, n, p] = wx, wy
            contact[n, p] = False
            return
    motion[0, n, p], motion[1, n, p] = x, y
    motion[2, n, p], motion[3, n, p] = 0.0, 0.0
    contact[n, p] = True

"""Points against the body's own moving lines (paper §3, eq. 4 with A and B moving), an option.

A point that hits one of its body's lines (not one it belongs to) sticks to it where it hit, at u along
the line (§3.3): P is put on the line at u, and the relative velocity at the contact is removed by an
impulse shared by P and the line's ends. While the contact holds, P is
kept on A + u (B - A) by a correcting force of eq. 3's form that the line's two ends share by u; the
contact lets go when that force would have to pull P onto the line.
"""

from __future__ import annotations

import numpy as np

CONTACT_RIGIDITY = 0.3
"""r of eq. 3 for the force that keeps a stuck point on its line."""
RELEASE_GAP = 1e-6
"""metres a released point is moved off its line, to the side it came from."""
_EPS = 1e-9


class SelfContactPlan:
    """Flat point-line pair indices for a batch: every point with every line it is not an end of."""

    def __init__(self, body, n: int):
        pts, lines = np.nonzero(~body.own_line)
        p = body.n_points
        base = (np.arange(n) * p)[:, None]
        self.pair_p = (base + pts).ravel()
        self.pair_a = (base + body.line_i[lines]).ravel()
        self.pair_b = (base + body.line_j[lines]).ravel()
        self.pair_line = np.broadcast_to(lines, (n, len(lines))).ravel()
        self.line_i, self.line_j = body.line_i, body.line_j
        self.n_points = p


def _ends(plan: SelfContactPlan, stuck, line):
    base = (stuck // plan.n_points) * plan.n_points
    return base + plan.line_i[line], base + plan.line_j[line]


def contact_forces(pos, vel, inv_mass, contact_line, contact_u, side, plan: SelfContactPlan, dt):
    """Forces (2, N·P) that hold every stuck point on its line; also the flat indices of the stuck
    points and whether each contact still presses."""
    stuck = np.flatnonzero(contact_line >= 0)
    force = np.zeros_like(pos)
    if stuck.size == 0:
        return force, stuck, np.zeros(0, dtype=bool)
    a, b = _ends(plan, stuck, contact_line[stuck])
    wb = contact_u[stuck]
    wa = 1.0 - wb
    # C = P - (wa A + wb B) is held at 0 with eq. 3's relative acceleration r (-C - C' t) / t².
    c = pos[:, stuck] - (wa * pos[:, a] + wb * pos[:, b])
    c_rate = vel[:, stuck] - (wa * vel[:, a] + wb * vel[:, b])
    k = inv_mass[stuck] + wa * wa * inv_mass[a] + wb * wb * inv_mass[b]
    f = -CONTACT_RIGIDITY * (c + c_rate * dt) / (dt * dt) / np.where(k > 0, k, np.inf)
    pressing = (f * side[:, stuck]).sum(axis=0) >= 0
    f = f * pressing
    size = pos.shape[1]
    for c_ in range(2):
        force[c_] = (np.bincount(stuck, f[c_], minlength=size)
                     - np.bincount(a, f[c_] * wa, minlength=size)
                     - np.bincount(b, f[c_] * wb, minlength=size))
    return force, stuck, pressing


def release(new_pos, points, lines, u, side, plan: SelfContactPlan) -> None:
    """Put let-go points back on their lines (the holding force lets them sag into it a little)
    and a hair off to the side they came from, so the next test of eq. 4 knows that side."""
    a, b = _ends(plan, points, lines)
    new_pos[:, points] = ((1.0 - u) * new_pos[:, a] + u * new_pos[:, b]
                          + RELEASE_GAP * side[:, points])


def collide(old_pos, new_pos, new_vel, inv_mass, eligible, contact_line, contact_u, side,
            plan: SelfContactPlan) -> None:
    """Find each eligible point's first hit on a body line during the step (eq. 4) and stick it
    there; all arrays are flat (…, N·P) and updated in place."""
    p, a, b = plan.pair_p, plan.pair_a, plan.pair_b
    ok = eligible[p]
    p0, p1 = old_pos[:, p], new_pos[:, p]
    a0, a1, b0, b1 = old_pos[:, a], new_pos[:, a], old_pos[:, b], new_pos[:, b]
    # §3.1: the bounding boxes of the point's motion and of the line's motion must meet.
    low = np.minimum(np.minimum(a0, a1), np.minimum(b0, b1))
    high = np.maximum(np.maximum(a0, a1), np.maximum(b0, b1))
    meet = ok & np.all((np.minimum(p0, p1) <= high) & (np.maximum(p0, p1) >= low), axis=0)
    cand = np.flatnonzero(meet)
    if cand.size == 0:
        return
    p0, p1, a0, a1, b0, b1 = (v[:, cand] for v in (p0, p1, a0, a1, b0, b1))
    w, e = p0 - a0, b0 - a0
    dw = (p1 - p0) - (a1 - a0)
    de = (b1 - b0) - (a1 - a0)

    def cross(s, t):
        return s[0] * t[1] - s[1] * t[0]

    # Eq. 4: P(t) on the line A(t)B(t) means cross(W + Dw t, E + De t) = 0, a quadratic in t.
    c0 = cross(w, e)
    c1 = cross(w, de) + cross(dw, e)
    c2 = cross(dw, de)
    t = _first_root(c0, c1, c2)
    wt, et = w + dw * t, e + de * t
    u = (wt * et).sum(axis=0) / np.maximum((et * et).sum(axis=0), 1e-300)
    hit = (c0 != 0) & (t <= 1) & (u >= -_EPS) & (u <= 1 + _EPS)
    if not hit.any():
        return
    cand, t, u, c0 = cand[hit], t[hit], np.clip(u[hit], 0, 1), c0[hit]
    # Keep each point's earliest hit.
    point = p[cand]
    order = np.lexsort((t, point))
    _, first = np.unique(point[order], return_index=True)
    pick = order[first]
    cand, t, u, c0, point = cand[pick], t[pick], u[pick], c0[pick], point[pick]
    ia, ib = a[cand], b[cand]
    # Inelastic (§3.3): P is put where it hit, at u on the line. The paper also puts A and B back
    # to the time of the hit; we leave them where the step took them, since moving them back would
    # carry them through other points that rest on them, and put P at u on the moved line.
    wa, wb = 1.0 - u, u
    new_pos[:, point] = wa * new_pos[:, ia] + wb * new_pos[:, ib]
    # Infinite friction: remove the relative velocity at the contact with one shared impulse.
    rel = new_vel[:, point] - (wa * new_vel[:, ia] + wb * new_vel[:, ib])
    k = inv_mass[point] + wa * wa * inv_mass[ia] + wb * wb * inv_mass[ib]
    impulse = rel / np.where(k > 0, k, np.inf)
    new_vel[:, point] -= inv_mass[point] * impulse
    new_vel[:, ia] += wa * inv_mass[ia] * impulse
    new_vel[:, ib] += wb * inv_mass[ib] * impulse
    edge = new_pos[:, ib] - new_pos[:, ia]
    normal = np.stack([edge[1], -edge[0]]) * np.sign(c0)
    side[:, point] = normal / np.maximum(np.sqrt((normal * normal).sum(axis=0)), 1e-300)
    contact_line[point] = plan.pair_line[cand]
    contact_u[point] = u


def _first_root(c0, c1, c2):
    """Smallest root in [0, 1] of c0 + c1 t + c2 t², or 2 where there is none."""
    none = np.full(c0.shape, 2.0)
    linear = np.abs(c2) <= 1e-12 * (np.abs(c1) + np.abs(c0) + 1e-300)
    disc = c1 * c1 - 4 * c2 * c0
    root = np.sqrt(np.maximum(disc, 0.0))
    q = -0.5 * (c1 + np.where(c1 >= 0, root, -root))
    t1 = np.divide(q, c2, out=none.copy(), where=~linear & (c2 != 0))
    t2 = np.divide(c0, q, out=none.copy(), where=~linear & (q != 0))
    tl = np.divide(-c0, c1, out=none.copy(), where=linear & (c1 != 0))
    quad_ok = ~linear & (disc >= 0)
    roots = np.stack([np.where(quad_ok, t1, 2.0), np.where(quad_ok, t2, 2.0),
                      np.where(linear, tl, 2.0)])
    roots = np.where((roots >= 0) & (roots <= 1), roots, 2.0)
    return roots.min(axis=0)

"""Population-batched physics of points and lines (paper §2.1) with continuous point-vs-line collisions
and sticky contacts (paper §3).

The state is plain data with a leading individual axis (N, ...); `step` advances every individual by one
time step. Inside a step there is no Python loop over individuals, points or lines.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .params import Params

from . import selfcontact
from .model import Model
from .selfcontact import SelfContactPlan
from .terrain import TerrainBatch


@dataclass(frozen=True)
class PhysicsParams(Params):
    dt: float = 1.0 / 180.0
    """seconds per step. Eq. 3 makes a line a spring of stiffness r m / dt², so the step sets how
    stiff bodies are: at 1/180 s the bundled creatures stand with lines within 2% of their drawn
    length (1% at 1/240 s; at 1/120 s they sag by 5% and fold), and a paper-scale evolution fits
    in about five minutes on two cores. Frames between steps are interpolated."""
    gravity: float = 9.81
    """m/s², magnitude; gravity pulls -y."""
    drag: float = 0.1
    """1/s: drag acceleration is -drag × velocity; 0 turns drag off."""
    muscle_strength: float = 100.0
    """m/s²: the largest relative acceleration eq. 3 lets a muscle give its two ends. Without a
    bound a muscle's strength grows as 1/dt² (eq. 3 corrects a share of the error per step), and
    creatures at small steps jump and tumble instead of walking."""
    self_collision: bool = False
    """also collide points with the body's own lines (the lines they don't belong to)."""
    terrain_segments: int = 3
    """terrain segments each moving point is tested against per step, from the one under the left
    end of its motion (a point at 100 m/s moves 0.83 m per default step; generated segments are
    0.25 m). A point that would still end below the ground is put back on it."""
    clearance: float = 0.001
    """metres: the creature starts this far above the highest ground under its points."""

    def check(self) -> None:
        if not (0 < self.dt <= 0.05):
            raise ValueError(f"time step {self.dt} s must be in (0, 0.05]")
        if not (0 <= self.gravity < 1000):
            raise ValueError(f"gravity {self.gravity} must be a magnitude in [0, 1000) m/s²")
        if not (0 <= self.drag < 1 / self.dt):
            raise ValueError(f"drag {self.drag} must be in [0, 1/dt) 1/s")
        if not (0 < self.muscle_strength < 1e6):
            raise ValueError(f"muscle strength {self.muscle_strength} must be in (0, 1e6) m/s²")
        if not (1 <= self.terrain_segments <= 64):
            raise ValueError("terrain_segments must be between 1 and 64")


MAX_JOINT_GAIN = 1.6
"""Largest sum of eq. 3 rigidities at one point (see Body.gain)."""
MAX_ERROR = 0.1
"""Largest length error eq. 3 acts on, as a share of the drawn length: the strength of a line."""
MAX_TURN_PER_STEP = 0.5
"""radians: the fastest a line may turn in one step (see step)."""


class Body:
    """Static arrays of a model, shared by every individual."""

    def __init__(self, model: Model):
        self.model = model
        self.n_points = model.n_points
        self.n_lines = model.n_lines
        self.line_i = model.lines[:, 0].copy()
        self.line_j = model.lines[:, 1].copy()
        self.inv_mass = np.where(model.fixed, 0.0, 1.0 / model.mass)
        self.movable = ~model.fixed
        self.mass = np.where(model.fixed, 0.0, model.mass)
        self.rest_length = model.rest_length
        self.rigidity = model.rigidity.copy()
        # Every line corrects its error at once (a Jacobi sweep), so a point held by k lines gets
        # k corrections: eq. 3 is stable for r < 4 on one line, and about k r < 4 at a point of k
        # lines; worse, the worst-case mode of a joint grows up to about twice the sum of its
        # rigidities. Lines at crowded joints are softened to keep k r <= 1.6; both ends get equal
        # and opposite forces, so momentum is kept.
        degree = np.bincount(model.lines.ravel(), minlength=model.n_points)
        self.crowd = np.maximum(degree[self.line_i], degree[self.line_j])
        self.gain = np.minimum(self.rigidity, MAX_JOINT_GAIN / self.crowd)
        self.muscle_lines = np.flatnonzero(model.muscle)
        # Lines a point belongs to are skipped by its self-collision test.
        own = np.zeros((self.n_points, self.n_lines), dtype=bool)
        own[self.line_i, np.arange(self.n_lines)] = True
        own[self.line_j, np.arange(self.n_lines)] = True
        self.own_line = own

    def centre_of_mass_x(self, x):
        """Mass-weighted mean x (N,) of the movable points."""
        return (x * self.mass).sum(axis=1) / self.mass.sum()


@dataclass
class State:
    """Positions (m) and velocities (m/s) as (2, N, P) arrays (x then y), per-line target lengths
    (N, L) in metres, and the contacts (N, P)."""

    pos: np.ndarray
    vel: np.ndarray
    target_length: np.ndarray
    contact: np.ndarray
    """(N, P) bool: the touch sensor; a point in contact is held where it touched."""
    contact_normal: np.ndarray
    """(2, N, P): unit normal of the ground (or body line) at the contact, pointing away from it."""
    contact_line: np.ndarray
    """(N, P) int: the body line a point sticks to (self-collision), -1 for none."""
    contact_u: np.ndarray
    """(N, P): where along that line, 0 at its first point and 1 at its second."""

    @property
    def touch(self) -> np.ndarray:
        """(N, P) bool: the touch sensor of each point, on the ground or on the body."""
        return self.contact | (self.contact_line >= 0)

    @property
    def x(self) -> np.ndarray:
        return self.pos[0]

    @property
    def y(self) -> np.ndarray:
        return self.pos[1]

    def copy(self) -> "State":
        return State(**{f.name: getattr(self, f.name).copy() for f in fields(self)})


def initial_state(body: Body, ground: TerrainBatch, params: PhysicsParams) -> State:
    """Every individual in the drawn pose, at rest, lifted to stand just clear of its ground."""
    n, p = ground.n, body.n_points
    pos = np.empty((2, n, p))
    pos[0] = body.model.points[:, 0]
    pos[1] = body.model.points[:, 1]
    lift = np.max(np.where(body.movable, ground.height_at(pos[0]) - pos[1], -np.inf), axis=1)
    pos[1] += (lift + params.clearance)[:, None]
    return State(pos=pos, vel=np.zeros((2, n, p)),
                 target_length=np.broadcast_to(body.rest_length, (n, body.n_lines)).copy(),
                 contact=np.zeros((n, p), dtype=bool), contact_normal=np.zeros((2, n, p)),
                 contact_line=np.full((n, p), -1, dtype=np.intp), contact_u=np.zeros((n, p)))


class StepPlan:
    """Flat index arrays for a batch of `n` individuals of one body, built once per rollout."""

    def __init__(self, body: Body, n: int, params: PhysicsParams):
        self.body = body
        self.n = n
        p, n_lines = body.n_points, body.n_lines
        base = (np.arange(n) * p)[:, None]
        self.flat_i = (base + body.line_i).ravel()
        self.flat_j = (base + body.line_j).ravel()
        # bincount over both ends of every line (i-ends, then j-ends, for x then y) sums line
        # forces into points in line order: the same sums whatever the batch size.
        ends = np.concatenate([base + body.line_i, base + body.line_j], axis=1).ravel()
        self.ends_xy = np.concatenate([ends, ends + n * p])
        self.n_flat = n * p
        self.individual_of_point = np.repeat(np.arange(n), p)
        self.inv_mass = np.broadcast_to(body.inv_mass, (n, p)).ravel()
        self.weight = np.broadcast_to(body.mass * params.gravity, (n, p))
        # Eq. 3's gain r / t² per line: a = gain (d - v t).
        self.gain = np.broadcast_to(body.gain / params.dt ** 2, (n, n_lines)).ravel()
        limit = MAX_ERROR * body.rest_length
        limit[body.muscle_lines] = np.minimum(
            limit[body.muscle_lines],
            params.muscle_strength * params.dt ** 2 / body.gain[body.muscle_lines])
        self.error_high = np.broadcast_to(limit, (n, n_lines)).ravel()
        self.error_low = -self.error_high
        # The spin brake of a line, per second, shared out like the gains so that the brakes of
        # all lines at a point never sum to more than the excess.
        self.brake_gain = np.broadcast_to(1.0 / (body.crowd * params.dt), (n, n_lines)).ravel()
        self.self_contact = SelfContactPlan(body, n) if params.self_collision else None


def step(state: State, plan: StepPlan, ground: TerrainBatch, params: PhysicsParams) -> State:
    """Advance every individual by params.dt: eqs. 1–3, then collisions and contacts (§3)."""
    dt = params.dt
    n, p = state.contact.shape
    pos = state.pos.reshape(2, -1)
    vel = state.vel.reshape(2, -1)
    held = state.contact.ravel()
    inv_mass = np.where(held, 0.0, plan.inv_mass)

    # Eq. 3: per line, the relative acceleration r(d - v t)/t² along it, d the length error and
    # v the rate of change of length; shared between the two ends by inverse mass.
    fi, fj = plan.flat_i, plan.flat_j
    d = pos.take(fj, axis=1) - pos.take(fi, axis=1)
    length = np.sqrt(d[0] * d[0] + d[1] * d[1])
    u = d / np.maximum(length, 1e-12)
    dv = vel.take(fj, axis=1) - vel.take(fi, axis=1)
    along = dv * u
    rate = along[0] + along[1]
    w = inv_mass.take(fi) + inv_mass.take(fj)
    # A line with both ends held or fixed moves nothing and pushes on nothing.
    share = 1.0 / np.where(w > 0, w, np.inf)
    error = np.minimum(np.maximum(state.target_length.ravel() - length, plan.error_low), plan.error_high)
    force = plan.gain * (error - rate * dt) * share
    f = force * u
    # The explicit step cannot follow a line turning by more than about a radian per step: brake
    # any line spinning faster than MAX_TURN_PER_STEP back to that rate (equal and opposite, so
    # momentum is kept). Gaits never come near it; random drives that pump energy in would.
    spin2 = dv[0] * dv[0] + dv[1] * dv[1]
    limit2 = (MAX_TURN_PER_STEP / dt) ** 2 * (length * length)
    if np.any(spin2 > limit2):
        brake = np.maximum(1.0 - np.sqrt(limit2 / np.maximum(spin2, 1e-300)), 0.0)
        f -= dv * (brake * plan.brake_gain * share)
    f = f.reshape(2, n, -1)
    point_force = np.bincount(plan.ends_xy, np.concatenate([-f, f], axis=2).ravel(),
                              minlength=2 * plan.n_flat).reshape(2, n, p)
    contact_line, contact_u = state.contact_line, state.contact_u
    released = None
    if plan.self_contact is not None:
        released_from = state.contact_line.ravel()
        contact_line = contact_line.copy()
        held_force, stuck, pressing = selfcontact.contact_forces(
            pos, vel, inv_mass, contact_line.ravel(), contact_u.ravel(),
            state.contact_normal.reshape(2, -1), plan.self_contact, dt)
        point_force += held_force.reshape(2, n, p)
        released = stuck[~pressing]
        contact_line.ravel()[released] = -1

    # §3.3: a held point lets go once the force on it (lines and gravity) pulls it off the ground.
    contact = state.contact
    if held.any():
        normal = state.contact_normal
        pull = point_force[0] * normal[0] + (point_force[1] - plan.weight) * normal[1]
        contact = contact & (pull <= 0)

    free = (inv_mass > 0).reshape(n, p)
    acc = point_force * inv_mass.reshape(n, p) - params.drag * state.vel
    acc[1] -= params.gravity * free

    # Eqs. 1–2.
    new_pos = state.pos + state.vel * dt + acc * (0.5 * dt * dt)
    new_vel = state.vel + acc * dt
    if released is not None and released.size:
        selfcontact.release(new_pos.reshape(2, -1), released, released_from[released],
                            contact_u.ravel()[released], state.contact_normal.reshape(2, -1),
                            plan.self_contact)
    new = State(pos=new_pos, vel=new_vel, target_length=state.target_length,
                contact=contact.copy(), contact_normal=state.contact_normal.copy(),
                contact_line=contact_line, contact_u=contact_u.copy())
    if plan.self_contact is not None:
        eligible = free.ravel() & (contact_line.ravel() < 0)
        eligible[released] = False
        selfcontact.collide(pos, new_pos.reshape(2, -1), new_vel.reshape(2, -1), inv_mass,
                            eligible, contact_line.ravel(), new.contact_u.ravel(),
                            new.contact_normal.reshape(2, -1), plan.self_contact)
    _collide_terrain(state.pos, new, free, plan, ground, params)
    return new


_EPS = 1e-9
"""Tolerance of the hit test in t and u, so that rounding never lets a point slip through the
ground at its surface or between two segments."""


def _collide_terrain(old_pos, new: State, free, plan: StepPlan, ground: TerrainBatch,
                     params: PhysicsParams) -> None:
    """Continuous point-vs-terrain test (eq. 4 with the line at rest) and inelastic response."""
    x, y = old_pos
    nx, ny = new.pos
    # §3.1 bounding boxes: the highest ground within a cell of the point's start bounds the ground
    # under its motion unless it moved further than a cell.
    cell = ground.cell_of(x)
    top = ground.cell_top_near[cell + ground.base_cell]
    moved = np.abs(nx - x)
    maybe = free & ((np.minimum(y, ny) <= top) | (moved >= ground.cell))
    cand = np.flatnonzero(maybe)
    if cand.size == 0:
        return
    px, py = x.ravel()[cand], y.ravel()[cand]
    qx, qy = nx.ravel()[cand], ny.ravel()[cand]
    who = plan.individual_of_point[cand]
    lo = np.minimum(px, qx)
    seg0 = ground.segment_of(lo, ground.cell_of(lo) + who * ground.n_cells)
    last = who * ground.stride + ground.stride - 2
    seg = np.minimum(seg0[:, None] + np.arange(params.terrain_segments), last[:, None])

    ax, ay = ground.xs[seg], ground.ys[seg]
    ex, ey = ground.xs[seg + 1] - ax, ground.ys[seg + 1] - ay
    dx, dy = (qx - px)[:, None], (qy - py)[:, None]
    wx, wy = px[:, None] - ax, py[:, None] - ay
    # Eq. 4 with A' = A, B' = B is linear: P + D t = A + E u. Cross with E and with D:
    # t = (E × W) / (D × E), u = (D × W) / (D × E); approaching from above means D × E > 0.
    cross = dx * ey - dy * ex
    safe = np.where(cross > 0, cross, 1.0)
    t = (ex * wy - ey * wx) / safe
    u = (dx * wy - dy * wx) / safe
    hit = (cross > 0) & (t >= -_EPS) & (t <= 1) & (u >= -_EPS) & (u <= 1 + _EPS)
    k = np.argmin(np.where(hit, t, np.inf), axis=1)
    rows = np.arange(len(cand))
    stop = hit[rows, k]
    u_k = np.clip(u[rows, k], 0.0, 1.0)
    hx = np.where(stop, ax[rows, k] + ex[rows, k] * u_k, qx)
    hy = np.where(stop, ay[rows, k] + ey[rows, k] * u_k, qy)
    nrm_x, nrm_y = -ey[rows, k], ex[rows, k]
    # A point that moved past the tested segments and ends below the ground is put back on it,
    # straight up: rare (faster than 30 m/s sideways), but the ground must hold at any speed.
    far = np.flatnonzero(~stop & (np.abs(qx - px) > (params.terrain_segments - 1)
                                  * ground.min_segment))
    if far.size:
        end = ground.segment_of(qx[far], ground.cell_of(qx[far]) + who[far] * ground.n_cells)
        ground_y = ground.height_on(end, qx[far])
        below = qy[far] < ground_y
        far, end = far[below], end[below]
        hy[far] = ground_y[below]
        nrm_x[far] = ground.ys[end] - ground.ys[end + 1]
        nrm_y[far] = ground.xs[end + 1] - ground.xs[end]
        stop[far] = True
    if not stop.any():
        return
    norm = np.sqrt(nrm_x * nrm_x + nrm_y * nrm_y)
    idx = cand[stop]
    pos = new.pos.reshape(2, -1)
    pos[0, idx] = hx[stop]
    pos[1, idx] = hy[stop]
    normal = new.contact_normal.reshape(2, -1)
    normal[0, idx] = (nrm_x / norm)[stop]
    normal[1, idx] = (nrm_y / norm)[stop]
    new.vel.reshape(2, -1)[:, idx] = 0.0
    new.contact.ravel()[idx] = True
    if plan.self_contact is not None:
        # On the ground now, not on a line. (Without self-collision contact_line is the previous
        # state's own all -1 array, shared rather than copied, so it must not be written.)
        new.contact_line.ravel()[idx] = -1

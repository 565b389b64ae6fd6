"""Population-batched physics of points and lines (paper §2.1) with continuous point-vs-line collisions
and sticky contacts (paper §3).

The state is plain data with a leading individual axis (N, ...); `step` advances every individual by one
time step. Inside a step there is no Python loop over individuals, points or lines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .params import Params

from . import selfcontact
from .ground_contact import collide_terrain, slide
from .model import Model
from .selfcontact import SelfContactPlan
from .terrain import TerrainBatch


MAX_GRAVITY = 1000.0
"""m/s²: gravity must be less than this."""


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
    clearance: float = 0.001
    """metres: the creature starts this far above the highest ground under its points."""
    friction: float = math.inf
    """Coulomb coefficient μ of the ground (>= 0). Infinite: the paper's sticky contacts (§3.3),
    a held point never slides and a hit stops where it lands. Finite: a held point slides when
    the ground's side of the force on it exceeds μ times its press, and a landing point keeps
    its speed along the ground less μ times the speed it loses into it. Body contacts (self
    collision) stay sticky."""

    def check(self) -> None:
        if not (1e-5 <= self.dt <= 0.05):
            raise ValueError(f"time step {self.dt} s must be in [1e-05, 0.05]")
        if not (0 <= self.gravity < MAX_GRAVITY):
            raise ValueError(f"gravity {self.gravity} must be a magnitude in [0, {MAX_GRAVITY:g}) "
                             "m/s²")
        if not (0 <= self.drag < 1 / self.dt):
            raise ValueError(f"drag {self.drag} must be in [0, 1/dt) 1/s")
        if not (0 < self.muscle_strength < 1e6):
            raise ValueError(f"muscle strength {self.muscle_strength} must be in (0, 1e6) m/s²")
        if not (0 <= self.clearance <= 1):
            raise ValueError(f"clearance {self.clearance} must be in [0, 1] m")
        if not self.friction >= 0:
            raise ValueError(f"friction {self.friction} must be a number >= 0 or infinite")

    def to_dict(self) -> dict:
        d = super().to_dict()
        if math.isinf(self.friction):
            d["friction"] = None        # JSON has no infinity: null is the paper's sticky ground
        return d

    @classmethod
    def from_dict(cls, d: dict):
        """As Params.from_dict; friction null or infinite is the paper's sticky ground, absent
        (in files older than it) the default."""
        infinite = isinstance(d, dict) and (d.get("friction", 0) is None
                                            or d.get("friction") == math.inf)
        if infinite:
            d = {k: v for k, v in d.items() if k != "friction"}
        params = super().from_dict(d)
        return replace(params, friction=math.inf) if infinite else params


# Scalars as 0-d arrays: a numpy call costs some 0.4 µs less with one than with a Python float
# operand, with the same result bit for bit on the float64 states the step works on.
_ZERO, _ONE = np.array(0.0), np.array(1.0)
_NONZERO = np.array(1e-300)
"""added to or floored at, so that nothing divides by zero."""

MAX_JOINT_GAIN = 1.6
"""Largest sum of eq. 3 rigidities at one point (see Body.gain)."""
MAX_ERROR = 0.2
"""Largest length error eq. 3 acts on, as a share of the drawn length: the strength of a line. At
0.1 the muscles of the bundled creatures, pushing together at full strength, stretched thighs by
half and the gaits learned to use it; at 0.2 bones stay within about 20%."""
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
    """Positions (m) and velocities (m/s) of every point as one (4, N, P) array `motion` (x, y, vx,
    vy), per-line target lengths (N, L) in metres, and the contacts (N, P)."""

    motion: np.ndarray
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
    def pos(self) -> np.ndarray:
        """(2, N, P) metres, a view of motion."""
        return self.motion[:2]

    @property
    def vel(self) -> np.ndarray:
        """(2, N, P) m/s, a view of motion."""
        return self.motion[2:]

    @property
    def touch(self) -> np.ndarray:
        """(N, P) bool: the touch sensor of each point, on the ground or on the body."""
        return self.contact | (self.contact_line >= 0)

    @property
    def x(self) -> np.ndarray:
        return self.motion[0]

    @property
    def y(self) -> np.ndarray:
        return self.motion[1]


def initial_state(body: Body, ground: TerrainBatch, params: PhysicsParams) -> State:
    """Every individual in the drawn pose, at rest, set down to stand just clear of its ground;
    one with fixed points (anchors, pivots) stays where it is drawn, since those never move."""
    n, p = ground.n, body.n_points
    motion = np.zeros((4, n, p))
    motion[0] = body.model.points[:, 0]
    motion[1] = body.model.points[:, 1]
    under = ground.height_at(motion[0])
    if body.movable.all():
        lift = np.max(under - motion[1], axis=1)
        motion[1] += (lift + params.clearance)[:, None]
    else:
        # Drawn on the ground within rounding (check_under refuses deeper): on it, not in it.
        motion[1] = np.where(body.movable, np.maximum(motion[1], under), motion[1])
    return State(motion=motion,
                 target_length=np.broadcast_to(body.rest_length, (n, body.n_lines)).copy(),
                 contact=np.zeros((n, p), dtype=bool), contact_normal=np.zeros((2, n, p)),
                 contact_line=np.full((n, p), -1, dtype=np.intp), contact_u=np.zeros((n, p)))


class StepPlan:
    """Flat index arrays for a batch of `n` individuals of one body, built once per rollout."""

    def __init__(self, body: Body, n: int, params: PhysicsParams):
        self.n = n
        p, n_lines = body.n_points, body.n_lines
        # The signed incidence of lines on points (P, L): -1 at a line's first end, +1 at its
        # second. A matrix product with it takes the difference along every line exactly (one
        # term at each end, each product exact).
        incidence = np.zeros((p, n_lines))
        incidence[body.line_i, np.arange(n_lines)] = -1.0
        incidence[body.line_j, np.arange(n_lines)] = 1.0
        self.incidence = incidence
        self.incidence_abs = np.abs(incidence)
        # Line forces are added into points by ufunc.at over every line's first ends, then its
        # second ends, x then y: in line order, the same sums whatever the batch. (A matrix
        # product would add in an order BLAS picks by the batch's shape.)
        base = (np.arange(n) * p)[:, None]
        first, second = (base + body.line_i).ravel(), (base + body.line_j).ravel()
        self.first_ends = np.concatenate([first, first + n * p])
        self.second_ends = np.concatenate([second, second + n * p])
        self.individual_of_point = np.repeat(np.arange(n), p)
        self.movable = np.broadcast_to(body.movable, (n, p)).ravel()
        self.inv_mass = np.broadcast_to(body.inv_mass, (n, p)).ravel()
        # The step works in impulses (force × t, N s), so that eq. 2 is one product per point.
        self.gravity_impulse = np.zeros((2, n * p))
        self.gravity_impulse[1] = -np.broadcast_to(body.mass * params.gravity * params.dt,
                                                   (n, p)).ravel()
        """N s: gravity's pull on each movable point per step (0 for fixed points), x and y."""
        # Eq. 3's gain r / t² per line, times t: Δv = gain (d - v t).
        self.gain = np.broadcast_to(body.gain / params.dt, (n, n_lines)).ravel()
        self.line_inv_mass = np.broadcast_to(body.inv_mass @ self.incidence_abs,
                                              (n, n_lines)).ravel()
        """1/kg: the sum of the inverse masses of each line's two ends, held or not (0 for a
        line between fixed points); see line_share."""
        self.velocity_kept = np.array(1.0 - params.drag * params.dt)
        """share of its velocity a point keeps through drag in one step."""
        limit = MAX_ERROR * body.rest_length
        limit[body.muscle_lines] = np.minimum(
            limit[body.muscle_lines],
            params.muscle_strength * params.dt ** 2 / body.gain[body.muscle_lines])
        self.error_high = np.broadcast_to(limit, (n, n_lines)).ravel()
        self.error_low = -self.error_high
        self.turn_limit2 = np.array((MAX_TURN_PER_STEP / params.dt) ** 2)
        self.dt, self.half_dt = np.array(params.dt), np.array(0.5 * params.dt)
        """seconds: the step and half of it (the plan is made for one time step)."""
        # The share of a line's excess spin its brake takes out per step, shared out like the
        # gains so that the brakes of all lines at a point never sum to more than the excess.
        self.brake_gain = np.broadcast_to(1.0 / body.crowd, (n, n_lines)).ravel()
        self.self_contact = SelfContactPlan(body, n) if params.self_collision else None
        self.friction = None if math.isinf(params.friction) else np.array(params.friction)
        """the ground's μ, None for infinite (the paper's contacts, the step's own path)."""


def step(state: State, plan: StepPlan, ground: TerrainBatch, params: PhysicsParams) -> State:
    """Advance every individual by params.dt: eqs. 1–3, then collisions and contacts (§3).

    The new state shares the arrays that did not change with `state`; neither is written later."""
    n, p = state.contact.shape
    motion = state.motion.reshape(4, -1)
    pos, vel = motion[:2], motion[2:]
    held = state.contact.ravel()
    free = np.greater(plan.movable, held)
    inv_mass = plan.inv_mass * free
    impulse = point_impulses(line_impulses(state, plan, inv_mass), plan)
    contact_line, contact_u, normal = state.contact_line, state.contact_u, state.contact_normal
    released = released_from = None
    if plan.self_contact is not None:
        contact_line, contact_u, normal = contact_line.copy(), contact_u.copy(), normal.copy()
        released, released_from = hold_self_contacts(state, pos, vel, inv_mass, impulse,
                                                     contact_line, contact_u, plan, params.dt)
    contact = ground_contacts_kept(held, impulse, state.contact_normal, plan.friction)
    new_motion = integrate(motion, impulse, inv_mass, plan)
    if plan.self_contact is not None:
        collide_self(state, pos, new_motion, inv_mass, free, released, released_from,
                     contact_line, contact_u, normal, plan)
    hits = collide_terrain(motion, new_motion, free, plan, ground)
    if hits is not None:
        idx, at, ground_normal, hit_t = hits
        caught = idx
        if plan.friction is not None:
            at, stops = slide(new_motion[2:, idx], at, ground_normal, hit_t, plan.friction,
                              plan.dt, ground, plan.individual_of_point.take(idx))
            caught = idx[stops]
        new_motion[:, idx] = at
        contact[caught] = True
        if normal is state.contact_normal:
            normal = normal.copy()
        normal.reshape(2, -1)[:, idx] = ground_normal
        if plan.self_contact is not None:
            contact_line.ravel()[idx] = -1       # on the ground now, not on a line
    return State(motion=new_motion.reshape(4, n, p), target_length=state.target_length,
                 contact=contact.reshape(n, p), contact_normal=normal, contact_line=contact_line,
                 contact_u=contact_u)


def line_impulses(state: State, plan: StepPlan, inv_mass) -> np.ndarray:
    """Eq. 3, per line: the relative acceleration r(d - v t)/t² along it, d the length error and
    v the rate of change of length, shared between the two ends by inverse mass (`inv_mass`,
    flat (N·P,), 0 for points that do not move this step); then the brake (brake_fast_spins).
    As impulses per step (N s), f = force × t: (2, N·L), pulling each line's second end."""
    n, p = state.contact.shape
    rel = (state.motion.reshape(4 * n, p) @ plan.incidence).reshape(4, -1)  # dx, dy, dvx, dvy
    sq = rel * rel
    length_spin2 = sq[0::2] + sq[1::2]
    length2, spin2 = length_spin2[0], length_spin2[1]
    length = np.sqrt(length2)
    u = rel[:2] / (length + _NONZERO)
    dv = rel[2:]
    along = dv * u
    rate = along[0] + along[1]
    w = (inv_mass.reshape(n, p) @ plan.incidence_abs).ravel()
    share = line_share(w, plan.line_inv_mass)
    error = np.minimum(np.maximum(state.target_length.ravel() - length, plan.error_low), plan.error_high)
    force = plan.gain * (error - rate * plan.dt) * share
    f = force * u
    brake_fast_spins(f, dv, length2, spin2, share, plan)
    return f


def brake_fast_spins(f, dv, length2, spin2, share, plan: StepPlan) -> None:
    """The brake (not in the paper): take out of the line impulses `f` (in place) the spin of any
    line turning faster than MAX_TURN_PER_STEP, back to that rate (equal and opposite, so
    momentum is kept). The explicit step cannot follow a line turning by more than about a
    radian per step; gaits never come near it, random drives that pump energy in would.
    `dv` is (2, N·L) the lines' relative velocities, `length2` and `spin2` their squared lengths
    and relative speeds, `share` eq. 3's inverse-mass share."""
    # The fastest spin against the shortest line's limit first: when even that is within it,
    # so is every line (rounding is monotonic), and the full test is skipped (most steps).
    if not np.maximum.reduce(spin2) <= plan.turn_limit2 * np.minimum.reduce(length2):
        limit2 = plan.turn_limit2 * length2
        if np.logical_or.reduce(spin2 > limit2):
            brake = np.maximum(_ONE - np.sqrt(limit2 / np.maximum(spin2, _NONZERO)), _ZERO)
            f -= dv * (brake * plan.brake_gain * share)


def point_impulses(f, plan: StepPlan) -> np.ndarray:
    """(2, N·P) N s: gravity's impulse on every point plus the line impulses `f` at their ends:
    a line pulls its first end towards the second (-f) and the second towards the first (+f)."""
    impulse = plan.gravity_impulse.copy()
    np.subtract.at(impulse.reshape(-1), plan.first_ends, f.reshape(-1))
    np.add.at(impulse.reshape(-1), plan.second_ends, f.reshape(-1))
    return impulse


def hold_self_contacts(state: State, pos, vel, inv_mass, impulse, contact_line, contact_u,
                       plan: StepPlan, dt):
    """§3.3 on the body: add to `impulse` (in place) the forces that hold every point stuck on a
    body line there, and let go (in `contact_line`) those whose contact no longer presses.
    Returns the flat indices of the let-go points and the lines they were on."""
    released_from = state.contact_line.ravel()
    held_force, stuck, pressing = selfcontact.contact_forces(
        pos, vel, inv_mass, contact_line.ravel(), contact_u.ravel(),
        state.contact_normal.reshape(2, -1), plan.self_contact, dt)
    impulse += held_force * dt
    released = stuck[~pressing]
    contact_line.ravel()[released] = -1
    return released, released_from


def ground_contacts_kept(held, impulse, contact_normal, friction=None) -> np.ndarray:
    """§3.3 on the ground, the release rule: a contact lasts while the force between the point
    and the ground is greater than zero. `impulse` (2, N·P) is the net force × dt on every point
    this step (gravity, every line and muscle, those whose ends are all held included (see
    line_share), and the holding forces of self-contacts), `contact_normal` (2, N, P) the
    ground's unit normal at each contact. A held point stays held (at rest, infinite friction:
    it never slides) while impulse · normal <= 0, and is let go when the net force pulls it away
    from the ground; it moves from the next step on. With a finite `friction` μ (Coulomb's
    static friction) it is also let go when the force along the ground exceeds μ times the
    force pressing it on. A new flat (N·P,) bool array, which the hits of the step may mark."""
    normal = contact_normal.reshape(2, -1)
    pull = impulse * normal
    press = pull[0] + pull[1]
    kept = held & (press <= _ZERO)
    if friction is None:
        return kept
    side_x, side_y = impulse[0] - press * normal[0], impulse[1] - press * normal[1]
    bound = friction * press
    return kept & (side_x * side_x + side_y * side_y <= bound * bound)


def integrate(motion, impulse, inv_mass, plan: StepPlan) -> np.ndarray:
    """Eqs. 1–2 with drag, of the flat (4, N·P) `motion`: v' = v + a t, and x + v t + a t²/2 is
    x + (v + v') t/2, a t being `impulse` times the inverse mass. A new (4, N·P) array."""
    pos, vel = motion[:2], motion[2:]
    new_motion = np.empty_like(motion)
    new_vel = np.add(vel * plan.velocity_kept, impulse * inv_mass, out=new_motion[2:])
    np.add(pos, (vel + new_vel) * plan.half_dt, out=new_motion[:2])
    return new_motion


def collide_self(state: State, pos, new_motion, inv_mass, free, released, released_from,
                 contact_line, contact_u, normal, plan: StepPlan) -> None:
    """Eq. 4 with the line moving: put let-go points back beside their lines, then stick every
    free point that hits a body line during the step to it (all in place)."""
    new_pos, new_vel = new_motion[:2], new_motion[2:]
    if released.size:
        selfcontact.release(new_pos, released, released_from[released],
                            contact_u.ravel()[released], state.contact_normal.reshape(2, -1),
                            plan.self_contact)
    eligible = free & (contact_line.ravel() < 0)
    eligible[released] = False
    selfcontact.collide(pos, new_pos, new_vel, inv_mass, eligible, contact_line.ravel(),
                        contact_u.ravel(), normal.reshape(2, -1), plan.self_contact)


def line_share(w_free, w_all):
    """The factor 1 / Σ w by which eq. 3's relative acceleration of a line becomes the impulse
    on its ends, Σ w the inverse masses of the ends that may move this step (`w_free`). A held
    or fixed end does not move, so the free end takes the whole correction. A line with both
    ends held (or one held, one fixed) moves nothing, but it still pulls on its ends as eq. 3
    would if they were free (`w_all`, every end's own inverse mass): that force is part of the
    net force on a held point that decides its release (see ground_contacts_kept), so that a
    flat foot or a creature lying on the ground can lift off by its own muscles."""
    w = np.where(w_free > _ZERO, w_free, w_all)
    return (w > _ZERO) / np.maximum(w, _NONZERO)

"""Finding a gait's stride in a steady recording (issue 16): the pose relative to the body, the
mean pose distance at every lag and its first deep minimum (the period: steady_stride, with how
well it repeats), two independent estimates of the period (the heights, the touch sensors), and
the start whose window best matches the window one cycle later. cycle.py picks the stretch,
cuts and closes the loop; both refuse a gait with CycleError."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .model import Model
from .simulate import FALL_GAP_S, FALL_REST_S, tilt, upper_points

MIN_PERIOD_S = 0.2
"""No stride is shorter: the fastest clock of eq. 13 has a period of 1/3 s."""
DEEP_SHARE = 0.25
"""A minimum of the pose distance is deep when it lies within this share of the way from the
deepest return up to the median distance: the first such one is the period, not its multiples."""
DEEP_TOLERANCE = 0.15
"""A minimum of the pose distance is deep, too, when it is at most this share above the deepest
return's: a stride that repeats nearly as well as a run of several does is the period. Evolved
gaits drift, so that over a whole recording a lag of several strides may match a little better
than one (a tripod's 4.84 s against its 1.59 s stride, 12% apart; a quadruped's 9.16 s against
2.16 s, 10%), and the loop of that lag holds 10-25 steps, not a stride."""
RETURN_SHARE = 0.75
"""A minimum of the pose distance is a return of the pose only where the distance is at most this
share of the largest it reached at any shorter lag: the pose went away and came back at least a
quarter of the way. A pose that drifts slowly is close to itself at short lags (an evolved biped:
98%), and a gait with no stride keeps about the same distance at every lag (an evolved strider:
86%); neither has a period. A sine-driven quadruped, whose feet wander slowly, comes back to 63-65%
at its drive's period."""
REFINE_SHARE = 0.05
"""find_period refines a return by a parabola fitted to the squared distance over lags within this
share of its own (at least one step either side)."""
TOUCH_WEIGHT = 0.05
"""A touch sensor that differs counts like a point this many body lengths away."""
VELOCITY_TIME_S = 0.1
"""Velocities enter the match cost times this: a mismatch of 1 m/s weighs like 0.1 m."""
TOUCH_SMOOTH_S = 0.1
"""seconds over which touch_period averages each touch sensor: half the shortest stride, so a
foot's taps within one stance (evolved feet tap down 2-6 times a stride) count as one stance
while a stride of MIN_PERIOD_S still shows."""
HELD_TOLERANCE_M = 1e-9
"""metres a touching point may move in one step and still count as held (rounding)."""


class Recording(NamedTuple):
    """A steady run on flat ground, one frame per physics step."""

    dt: float
    """seconds between frames."""
    start_time: float
    """simulated seconds at positions[0] (the warm-up's end)."""
    positions: np.ndarray
    """(F, P, 2) metres."""
    touch: np.ndarray
    """(F, P) bool: touch sensors."""
    fell_at: float | None
    """simulated seconds at which the fall rule saw the creature fall (in the warm-up or after),
    None if it did not."""

    @property
    def seconds(self) -> float:
        return (len(self.positions) - 1) * self.dt


class CycleError(ValueError):
    """A gait that makes no walk cycle (cycle.py); str() is one line that says why and the best
    match."""


def _body_mass(model: Model) -> np.ndarray:
    """Masses that count for the centre of mass: fixed points (infinite mass) do not move."""
    return np.where(model.fixed, 0.0, model.mass)


def _drawn_pose(model: Model) -> np.ndarray:
    """(P, 2): the drawn points about their centre of mass, the pose tilt turns from."""
    return model.points - centre_of_mass(model, model.points[None])[0]


def centre_of_mass(model: Model, positions) -> np.ndarray:
    """(F, 2) metres: mass-weighted mean of the movable points of (F, P, 2) positions."""
    mass = _body_mass(model)
    return np.einsum("fpc,p->fc", positions, mass) / mass.sum()


class _Positions(NamedTuple):
    """Frames in the shape tilt reads a State's positions in: x and y, (F, P)."""
    x: np.ndarray
    y: np.ndarray


def body_frame_pose(model: Model, positions) -> np.ndarray:
    """(F, P, 2): each frame's points minus its centre of mass, turned back by the body's turn from
    its drawn pose (simulate.tilt), so that a tilted body and an upright one compare by shape."""
    rel = positions - centre_of_mass(model, positions)[:, None, :]
    angle = tilt(_Positions(rel[..., 0], rel[..., 1]), _body_mass(model), _drawn_pose(model))
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return np.stack([c * rel[..., 0] + s * rel[..., 1], c * rel[..., 1] - s * rel[..., 0]], -1)


def pose_rows(model: Model, rec: Recording) -> np.ndarray:
    """(F, 3P): each frame's body-frame pose in body lengths and its touch sensors times
    TOUCH_WEIGHT, over sqrt(P) (a row's norm is an RMS over points), so that their lag_distance
    is D(lag): the RMS over points and over every pair of frames `lag` steps apart of the pose's
    difference (and TOUCH_WEIGHT per differing touch sensor), in body lengths. A frame's row
    depends on that frame alone, so a stretch's rows are a slice of these."""
    pose = body_frame_pose(model, rec.positions).reshape(len(rec.positions), -1)
    d = np.concatenate([pose / model.body_length, TOUCH_WEIGHT * rec.touch], axis=1)
    return d / math.sqrt(model.n_points)


def unrelated_distance(rows: np.ndarray) -> float:
    """The distance lag_distance of `rows` tends to between frames that have nothing to do with
    each other: sqrt 2 times the RMS spread of the rows about their mean. What D(P) is measured
    against to say how well a pose repeats, whatever the size of its excursion."""
    return math.sqrt(2 * float(rows.var(axis=0).sum()))


def lag_distance(d: np.ndarray, max_lag: int) -> np.ndarray:
    """(max_lag + 1,): the RMS over pairs of rows `lag` apart of |d(t + lag) - d(t)|, for rows
    d (F, C). Sums by FFT: D²(l) = (Σ|d(t)|² + Σ|d(t+l)|² - 2 Σ d(t)·d(t+l)) / (F - l)."""
    frames = len(d)
    size = 1 << int(math.ceil(math.log2(2 * frames)))
    spectrum = np.fft.rfft(d, size, axis=0)
    # Σ over columns before the inverse transform (it is linear): one inverse, not one a column.
    correlation = np.fft.irfft((spectrum.real ** 2 + spectrum.imag ** 2).sum(axis=1), size)
    norm = (d * d).sum(axis=1)
    head = np.concatenate([[0.0], np.cumsum(norm)])     # head[k] = Σ_{t<k} |d(t)|²
    lags = np.arange(max_lag + 1)
    total = head[frames - lags] + (head[frames] - head[lags]) - 2 * correlation[lags]
    return np.sqrt(np.maximum(total, 0.0) / (frames - lags))


def find_period(distance: np.ndarray, min_lag: int) -> float | None:
    """The period in steps: the first deep return (see RETURN_SHARE, DEEP_SHARE, DEEP_TOLERANCE)
    of `distance` at a lag >= min_lag, or the deepest return at a lag less than 1.5 times that
    one, refined to a fraction of a step (REFINE_SHARE); None if the pose never comes back."""
    d = distance
    inner = np.arange(max(min_lag, 1), len(d) - 1)
    minima = inner[(d[inner] < d[inner - 1]) & (d[inner] <= d[inner + 1])]
    minima = minima[d[minima] <= RETURN_SHARE * np.maximum.accumulate(d)[minima]]
    if not len(minima):
        return None
    deepest = d[minima].min()
    threshold = max(deepest + DEEP_SHARE * (np.median(d[min_lag:]) - deepest),
                    (1 + DEEP_TOLERANCE) * deepest)
    first = minima[d[minima] <= threshold][0]
    # The deepest return short of 1.5 first: a ragged valley (contacts make and break, a foot
    # chatters) has many dips, and no multiple of the period lies this close.
    near = minima[minima < 1.5 * first]
    k = int(near[np.argmin(d[near])])
    # The parabola that best fits D² within REFINE_SHARE of k: D² is quadratic about a return
    # (D is a V), and a ragged floor moves the vertex of three points by up to a frame or two.
    half = max(1, int(round(REFINE_SHARE * k)))
    lags = np.arange(max(1, k - half), min(len(d), k + half + 1))
    bend, slope, _ = np.polyfit(lags - k, d[lags] ** 2, 2)
    vertex = -slope / (2 * bend) if bend > 0 else 0.0
    return k + (vertex if abs(vertex) <= half else 0.0)


def best_return(distance: np.ndarray, min_lag: int) -> tuple[int, float]:
    """(lag, share): the lag >= min_lag at which the pose comes closest to coming back, and its
    distance as a share of the largest at any shorter lag (RETURN_SHARE is what a period needs)."""
    d = distance[max(min_lag, 1):]
    share = d / np.maximum(np.maximum.accumulate(distance)[max(min_lag, 1):], 1e-300)
    k = int(np.argmin(share))
    return max(min_lag, 1) + k, float(share[k])


class Stride(NamedTuple):
    """A stretch of a recording (or all of it) and the stride found to repeat in it."""

    rec: Recording
    rows: np.ndarray
    """its pose_rows."""
    period: float
    """steps."""
    match: float
    """the pose distance one period apart, body lengths."""
    repeat_share: float
    """match over unrelated_distance (cycle.Cycle.repeat_share)."""


def steady_stride(model: Model, rec: Recording, rows: np.ndarray, min_strides: int = 2) -> Stride:
    """The stride of a steady recording, found among lags up to half of it and refused unless it
    fits `min_strides` times; `rows` are its pose_rows."""
    name, dt = model.name, rec.dt
    min_lag = int(math.ceil(MIN_PERIOD_S / dt))
    max_lag = (len(rec.positions) - 1) // 2
    if max_lag < min_lag + 2:
        raise CycleError(f"the recording of {rec.seconds:g} s is shorter than two strides of "
                         f"at least {MIN_PERIOD_S:g} s: record longer")
    distance = lag_distance(rows, max_lag)
    period = find_period(distance, min_lag)
    if period is None:
        best, share = best_return(distance, min_lag)
        com_x = centre_of_mass(model, rec.positions[[0, -1]])[:, 0]
        raise CycleError(f"{name}: no stride repeats within {max_lag * dt:.2f} s, half the "
                         f"recording (best match {best * dt:.2f} s apart, "
                         f"{100 * distance[best]:.1f}% of body length, where the pose comes back "
                         f"only to {100 * share:.0f}% of its distance so far and a stride needs "
                         f"{100 * RETURN_SHARE:.0f}%; it travels {com_x[1] - com_x[0]:+.3f} m in "
                         f"{rec.seconds:.1f} s): the trajectory is shorter than two periods, or the "
                         "gait has none")
    match = float(np.interp(period, np.arange(len(distance)), distance))
    if min_strides * period > len(rec.positions) - 1:
        raise CycleError(f"{name}: a stride of {period * dt:.2f} s fits fewer than "
                         f"{min_strides} times in {rec.seconds:.1f} s")
    return Stride(rec, rows, period, match, match / unrelated_distance(rows))


def height_period(rec: Recording, min_lag: int) -> float | None:
    """The period in steps from another signal than the pose's, to check find_period by: the
    heights of all points as recorded (no centre of mass, no body frame, no horizontal travel,
    no touch), their RMS distance at every lag, and find_period's choice on it. One point's
    height will not do: a foot that scuffs flickers on the ground, and one foot may step at
    another rhythm than the whole body repeats."""
    heights = rec.positions[..., 1]
    return find_period(lag_distance(heights, (len(heights) - 1) // 2), min_lag)


def touch_period(rec: Recording, min_lag: int) -> float | None:
    """The period in steps from the touch sensors alone, a check on find_period that does not
    see the body's pitch (the heights do: a body that pitches on a clock of its own repeats its
    heights with the pitch, off any multiple of the stride): each sensor's share of time on the
    ground over TOUCH_SMOOTH_S, their RMS distance at every lag, and find_period's choice."""
    width = max(1, int(round(TOUCH_SMOOTH_S / rec.dt)))
    summed = np.concatenate([np.zeros((1, rec.touch.shape[1])),
                             np.cumsum(rec.touch, axis=0, dtype=np.float64)])
    share = (summed[width:] - summed[:-width]) / width        # the window ending at each step
    return find_period(lag_distance(share, (len(share) - 1) // 2), min_lag)


def multiple_miss(period: float, estimate: float | None) -> float | None:
    """How far (in the units given) a period lies from an independent estimate of it, at the
    whole multiple nearest their ratio: the estimate may repeat only every few strides (a body
    that pitches on a slower clock), or several times a stride (feet that touch down three
    times a stride); None without an estimate. A miss at a multiple of many strides says
    little: a return of the heights lies near some multiple of the stride whenever the stride
    repeats."""
    if estimate is None:
        return None
    if estimate >= period:
        return estimate - round(estimate / period) * period
    return period - round(period / estimate) * estimate


def at_steps(values: np.ndarray, u) -> np.ndarray:
    """values (F, ...) linearly interpolated at fractional frame indices u."""
    u = np.asarray(u, dtype=np.float64)
    j = np.minimum(np.floor(u).astype(int), len(values) - 2)
    f = (u - j).reshape(u.shape + (1,) * (values.ndim - 1))
    return values[j] * (1 - f) + values[j + 1] * f


def in_place_pose(model: Model, positions) -> np.ndarray:
    """(F, P, 2): x relative to the centre of mass, y as it is: what the loop keeps of the pose
    once the root has taken the horizontal travel."""
    pose = positions.copy()
    pose[..., 0] -= centre_of_mass(model, positions)[:, None, 0]
    return pose


class Start(NamedTuple):
    """best_start's answer."""

    step: int
    """the loop's first step s; -1 if no start qualifies."""
    cost: np.ndarray
    """(F,) the match cost of every start (inf where not a candidate)."""
    most_travel: float
    """metres: the most any loop of the recording travels, forward or back."""
    stuck: np.ndarray
    """(P,) bool: points held on the ground through the whole loop at some start that travels far
    enough (a loop that travels cannot close on them without dragging them)."""


def best_start(model: Model, rec: Recording, lag: float, window: int,
               min_travel: float) -> Start:
    """The step s whose frames s-window..s+window best match those `lag` steps later (mean over
    the window of the squared in-place pose difference, the velocity difference times
    VELOCITY_TIME_S and TOUCH_WEIGHT per differing sensor, in body lengths²), among starts whose
    loop carries the creature at least `min_travel` metres, forward or back, and in which every
    point leaves the ground or moves at least once (held_steps), so that the loop's closing can
    move it then."""
    scale = model.body_length
    pose = in_place_pose(model, rec.positions) / scale
    velocity = np.gradient(pose, rec.dt, axis=0) * VELOCITY_TIME_S
    d = np.concatenate([pose.reshape(len(pose), -1), velocity.reshape(len(pose), -1),
                        TOUCH_WEIGHT * rec.touch], axis=1)
    span = int(math.ceil(lag))
    n = len(d) - span - 1                      # frames t with t + lag inside the recording
    later = at_steps(d, np.arange(n) + lag)
    error = ((later - d[:n]) ** 2).sum(axis=1) / model.n_points
    summed = np.concatenate([[0.0], np.cumsum(error)])
    cost = np.full(len(d), np.inf)
    starts = np.arange(window, n - window)
    if not len(starts):
        return Start(-1, cost, 0.0, np.zeros(model.n_points, bool))
    cost[starts] = (summed[starts + window + 1] - summed[starts - window]) / (2 * window + 1)
    com_x = centre_of_mass(model, rec.positions)[:, 0]
    travel = np.abs(at_steps(com_x, starts + lag) - com_x[starts])
    moved = np.concatenate([np.zeros((1, model.n_points)),
                            np.cumsum(~held_steps(rec), axis=0)])
    still = moved[starts + span] == moved[starts]             # (S, P) held all through
    far = travel >= min_travel
    cost[starts[~far | still.any(axis=1)]] = np.inf
    stuck = still[far].any(axis=0) if far.any() else np.zeros(model.n_points, bool)
    step = int(np.argmin(cost)) if np.isfinite(cost).any() else -1
    return Start(step, cost, float(travel.max()), stuck)


def first_fall(model: Model, positions, touch, fall_angle: float,
               frame_s: float) -> int | None:
    """The first of (F, P, 2) frames, `frame_s` seconds apart, in which the fall rule of
    simulate.rollout sees the creature down: turned further than `fall_angle` degrees, or with
    a body point resting on the ground (off it for FALL_GAP_S at most) for FALL_REST_S."""
    turned = np.abs(tilt(_Positions(positions[..., 0], positions[..., 1]), _body_mass(model),
                         _drawn_pose(model)))
    on = touch[:, upper_points(model)]
    rest_from = np.full(on.shape[1], -math.inf)
    last_on = np.full(on.shape[1], -math.inf)
    rested = np.zeros(len(on), dtype=bool)
    for f, now in enumerate(on):
        t = f * frame_s
        rest_from = np.where(now & (t - last_on > FALL_GAP_S + frame_s * 1.5), t, rest_from)
        last_on = np.where(now, t, last_on)
        rested[f] = (now & (t - rest_from >= FALL_REST_S - frame_s / 2)).any()
    down = (turned > math.radians(fall_angle)) | rested
    return int(np.argmax(down)) if down.any() else None


def held_steps(rec: Recording) -> np.ndarray:
    """(F - 1, P) bool: the point is held on the ground through each step: touching before and
    after and not moved (a foot that scuffs, letting go and sticking again within a step, is
    not held)."""
    moved = np.hypot(*np.moveaxis(rec.positions[1:] - rec.positions[:-1], -1, 0))
    return rec.touch[:-1] & rec.touch[1:] & (moved <= HELD_TOLERANCE_M)


def planted_slide(world: np.ndarray, planted: np.ndarray) -> np.ndarray:
    """(P,) metres: the furthest each point moves from where it was at the start of a run of
    frames in which it is planted; world (F, P, 2), planted (F, P) bool."""
    worst = np.zeros(planted.shape[1])
    for k in range(planted.shape[1]):
        run_start = None
        for f in range(len(planted)):
            if not planted[f, k]:
                run_start = None
                continue
            if run_start is None:
                run_start = f
            worst[k] = max(worst[k], np.hypot(*(world[f, k] - world[run_start, k])))
    return worst

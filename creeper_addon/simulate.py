"""Running creatures: the control loop around the physics (paper §4.2, §5.1) and trajectories.

`rollout` simulates a batch of individuals, each on its own ground, with a batched controller; the
paper's simulation mode (`simulate_trajectory`) is a rollout of one that records frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from .params import Params

from .controller import sum_in_order
from .model import Model
from .physics import Body, PhysicsParams, State, StepPlan, initial_state, step
from .style import StyleParams, StyleWatch, drawn_about_centre, fitness, styled_fitness, tilt
from .terrain import Terrain, TerrainBatch

__all__ = ["ControlParams", "PhysicsParams", "Rollout", "fitness", "rollout",
           "simulate_trajectory", "stayed_physical", "tilt", "trial_measures", "trial_score"]


@dataclass(frozen=True)
class ControlParams(Params):
    rate_hz: float = 20.0
    """control steps per simulated second: how often the network reads its sensors and acts."""
    max_delta: float = 0.1
    """largest change of a muscle's target length per control step, as a share of its drawn
    length (an output of ±1)."""
    min_ratio: float = 0.6
    max_ratio: float = 1.4
    """a muscle's target length is kept within these shares of its drawn length."""
    length_filter: float = 0.5
    """share of the newly measured muscle length taken into the filtered length each control
    step (1 = no filtering)."""

    def check(self) -> None:
        if not (0 < self.rate_hz <= 1000):
            raise ValueError(f"control rate {self.rate_hz} Hz must be in (0, 1000]")
        if not (0 < self.max_delta <= 1):
            raise ValueError(f"max_delta {self.max_delta} must be in (0, 1]")
        # The network reads a muscle's length as a share of its room to grow (max_ratio - 1).
        if not (0 < self.min_ratio <= 1 < self.max_ratio):
            raise ValueError(f"muscle limits need 0 < min_ratio <= 1 < max_ratio, not "
                             f"{self.min_ratio:g} and {self.max_ratio:g}")
        if not (0 < self.length_filter <= 1):
            raise ValueError(f"length_filter {self.length_filter} must be in (0, 1]")


@dataclass
class Rollout:
    distance: np.ndarray
    """(N,) metres: forward (x) travel of the centre of mass from start to end (eq. 14), or with
    the fall rule the distance credited to a fallen individual (see rollout)."""
    travel: np.ndarray
    """(N,) metres: forward (x) travel of the centre of mass from start to end, fallen or not
    (to the fall, where the trial ended there)."""
    energy: np.ndarray
    """(N,): Σ over control steps and outputs of |Δ output| (eq. 14's energy term), with the fall
    rule only up to the fall."""
    spent: np.ndarray
    """(N,): the same Σ over the whole trial, fallen or not (to the fall, where it ended there)."""
    final: State
    """The state at the end: for an individual whose trial ended at its fall, at the fall."""
    frames: np.ndarray | None = None
    """(F, N, P, 2) metres: positions at each recorded frame, frame 0 = the start."""
    touch: np.ndarray | None = None
    """(F, N, P) bool: touch sensors at each recorded frame."""
    fell: np.ndarray | None = None
    """(N,) bool: individuals that fell (see rollout's fall_angle); None if not watched."""
    fell_at: np.ndarray | None = None
    """(N,) seconds into the trial at which each fell (NaN: it did not); None if not watched."""
    style: dict | None = None
    """(N,) arrays of the style measures (style.StyleWatch.result), over the whole trial (to the
    fall, where it ended there)."""


def rollout(model: Model, controller, terrains: list[Terrain], seconds: float,
            physics: PhysicsParams = PhysicsParams(), control: ControlParams = ControlParams(),
            record_fps: float | None = None, fall_angle: float | None = None,
            end_at_fall: bool = False) -> Rollout:
    """Simulate len(terrains) individuals for `seconds`; `controller.forward(inputs, t)` drives
    the muscles of all of them at once (None: muscles hold their drawn length).

    With `fall_angle` (degrees), an individual has fallen when its body turns further than that
    from its drawn pose (see tilt) or when a point drawn in the upper half of its height
    (upper_points) rests on the ground for FALL_REST_S (rest_looks): its energy is the one at
    the control step it fell, and its distance the one it had made by then times the share of
    the trial it stayed up, so that a gait that lasts beats a dash that ends on the ground. It
    is not stopped, so recorded frames go on; with `end_at_fall` (as evolution scores a trial,
    and no frames) its trial ends there: its final state, travel, spent energy and style
    measures are those at the fall, so that the compiled backend need not simulate what nothing
    reads."""
    check_end_at_fall(end_at_fall, record_fps)
    body = Body(model)
    ground = TerrainBatch(terrains)
    n = ground.n
    plan = StepPlan(body, n, physics)
    state = initial_state(body, ground, physics)
    dt = physics.dt
    n_steps = int(round(seconds / dt))
    steps_per_control = max(1, int(round(1.0 / (control.rate_hz * dt))))
    muscles = MuscleIO(body, n, control, state)
    previous_out = None
    energy = np.zeros(n)
    spent = np.zeros(n)
    start_x = body.centre_of_mass_x(state.x)
    falls = FallWatch(body, n, fall_angle, start_x, end_at_fall,
                      *rest_looks(steps_per_control, dt))
    style = StyleWatch(body, n, control.rate_hz, seconds)

    recorder = _Recorder(record_fps, dt, n_steps, state) if record_fps else None
    for s in range(n_steps):
        control_step = s % steps_per_control == 0
        if falls.on and control_step:
            falls.look(state, s / n_steps)
        if control_step:
            style.look(state, s * dt, falls.live)
        if controller is not None and muscles.count and control_step:
            out = controller.forward(muscles.inputs(state), s * dt)
            if previous_out is not None:
                step_energy = output_change(out, previous_out)
                spent += step_energy * falls.live
                energy += step_energy * falls.standing
            previous_out = out
            muscles.apply(state, out)
        previous = state
        state = step(state, plan, ground, physics)
        if recorder:
            recorder.add(s, previous, state)
    state = falls.ended(state)
    travel = body.centre_of_mass_x(state.x) - start_x
    distance = np.where(falls.standing, travel, falls.fall_distance)
    fell = ~falls.standing if falls.on else None
    fell_at = falls.fall_share * seconds if falls.on else None
    frames, touch = recorder.result() if recorder else (None, None)
    return Rollout(distance, travel, energy, spent, state, frames, touch, fell, fell_at,
                   style.result(n))


class MuscleIO:
    """The network's side of the muscles (§4.2) for a batch of `n`: the inputs it reads, and
    its outputs applied to the muscles' target lengths."""

    def __init__(self, body: Body, n: int, control: ControlParams, start: State):
        lines = body.muscle_lines
        self.count = len(lines)
        self.rest = body.rest_length[lines]
        self.low, self.high = control.min_ratio * self.rest, control.max_ratio * self.rest
        self.length_scale = (control.max_ratio - 1.0) * self.rest
        self.delta_scale = control.max_delta * self.rest
        self.length_filter = control.length_filter
        # Flat indices (N, M) of every muscle's two ends, and of its target among the (N, L) lines.
        per_point = (np.arange(n) * body.n_points)[:, None]
        self.ends = per_point + body.line_i[lines], per_point + body.line_j[lines]
        self.targets = ((np.arange(n) * body.n_lines)[:, None] + lines).ravel()
        self.filtered = _line_lengths(start, *self.ends)

    def inputs(self, state: State) -> np.ndarray:
        """(N, 2M + P): per muscle its filtered length (as a share of its room to grow) and its
        change since the last control step (as a share of the largest change an output makes),
        then the touch sensor of every point (§4.2's inputs)."""
        measured = _line_lengths(state, *self.ends)
        filtered = self.filtered + self.length_filter * (measured - self.filtered)
        inputs = np.concatenate([(filtered - self.rest) / self.length_scale,
                                 (filtered - self.filtered) / self.delta_scale,
                                 state.touch.astype(np.float64)], axis=1)
        self.filtered = filtered
        return inputs

    def apply(self, state: State, out) -> None:
        """Outputs (N, M) in [-1, 1] change the muscles' target lengths by up to max_delta of
        their drawn lengths, kept within [min_ratio, max_ratio] of them (a new array in
        `state`)."""
        target = state.target_length.copy()
        moved = target.take(self.targets).reshape(out.shape) + out * self.delta_scale
        target.reshape(-1)[self.targets] = np.minimum(np.maximum(moved, self.low),
                                                      self.high).ravel()
        state.target_length = target


def output_change(out, previous_out) -> np.ndarray:
    """(N,): Σ over the outputs of |x_n^(h) - x_n^(h+1)| between two control steps, the energy
    of eq. 14."""
    # Summed over the muscles in their order: `out` is a transposed view, and numpy's sum over
    # its rows adds in another order for a batch of one.
    return sum_in_order(np.abs(out - previous_out).T)


def check_end_at_fall(end_at_fall: bool, record_fps) -> None:
    if end_at_fall and record_fps:
        raise ValueError("a recorded rollout runs to its end: end_at_fall takes no record_fps")


class FallWatch:
    """The fall rule (not in the paper; see settings.DEFAULT_FALL_ANGLE) for a batch of `n`:
    `standing` says who has not fallen, `fall_distance` what the fallen are credited; with `end`
    (rollout's end_at_fall), `live` who is still in the trial and `ended` the state each left it
    in (else every one is live to the end). A body point counts once it has rested on the
    ground for `rest` control steps (looks), off it for no more than `gap` looks at a time (see
    rest_looks)."""

    def __init__(self, body: Body, n: int, fall_angle: float | None, start_x, end: bool = False,
                 rest: int = 0, gap: int = 0):
        self.body, self.start_x, self.rest, self.gap = body, start_x, rest, gap
        self.looked = 0
        """control steps looked at so far."""
        self.on = bool(fall_angle) and body.mass.sum() > 0
        self.end = end and self.on
        self.at_fall: State | None = None
        self.standing = np.ones(n, dtype=bool)
        self.fall_distance = np.zeros(n)
        self.fall_share = np.full(n, np.nan)
        """The share of the trial gone by when each fell (NaN: still standing)."""
        if self.on:
            self.max_tilt = math.radians(fall_angle)
            self.drawn = drawn_about_centre(body)
            self.upper = upper_points(body.model)
            self.rest_from = np.zeros((n, len(self.upper)), dtype=np.int64)
            self.last_on = np.full((n, len(self.upper)), -1 - gap, dtype=np.int64)
            """the look each upper point's present rest began, and the last look it was on."""

    def look(self, state: State, stood: float) -> None:
        """Mark who fell by now (turned past the angle, or an upper point resting on the
        ground), and credit them their distance so far times `stood`, the share of the trial
        gone by."""
        body = self.body
        k, on = self.looked, state.contact[:, self.upper]
        self.looked += 1
        self.rest_from = np.where(on & (k - self.last_on > self.gap + 1), k, self.rest_from)
        self.last_on = np.where(on, k, self.last_on)
        fell = self.standing & ((np.abs(tilt(state, body.mass, self.drawn)) > self.max_tilt)
                                | (on & (k - self.rest_from >= self.rest)).any(axis=1))
        if fell.any():
            self.fall_distance[fell] = (body.centre_of_mass_x(state.x) - self.start_x)[fell] * stood
            self.fall_share[fell] = stood
            self.standing &= ~fell
            if self.end:
                self._keep(state, fell)

    @property
    def live(self):
        """(N,) bool, who is still in the trial (True for all without `end`)."""
        return self.standing if self.end else True

    def _keep(self, state: State, rows) -> None:
        if self.at_fall is None:
            self.at_fall = State(**{k: v.copy() for k, v in vars(state).items()})
            return
        for name, value in vars(state).items():
            kept = getattr(self.at_fall, name)
            # (2, N, P) and (4, N, P) arrays have the batch second, the others first.
            if value.ndim == 3:
                kept[:, rows] = value[:, rows]
            else:
                kept[rows] = value[rows]

    def ended(self, state: State) -> State:
        """The state at the trial's end: `state`, with the fallen's rows as they fell if the
        trial ends at a fall."""
        if self.at_fall is None:
            return state
        self._keep(state, self.standing)
        return self.at_fall


MAX_SPEED = 10.0
"""m/s: no stick figure walks this fast on average; a rollout that moved its centre of mass
further than this speed allows, or whose lines ended stretched beyond MAX_STRETCH times their drawn
length (muscles stop at 1.4), has left the range where the physics means anything."""
MAX_STRETCH = 2.0


def stayed_physical(model, result, seconds: float) -> np.ndarray:
    """(N,) bool: individuals whose rollout stayed physical. The others get distance and energy 0
    (so fitness 0: no offspring by eq. 15, ranked below every creature that walked forward), so
    evolution cannot breed a numerical blow-up into a "gait"."""
    x, y = result.final.x, result.final.y
    i, j = model.lines[:, 0], model.lines[:, 1]
    with np.errstate(all="ignore"):
        stretch = np.hypot(x[:, j] - x[:, i], y[:, j] - y[:, i]) / model.rest_length
        ok = (np.isfinite(result.distance) & np.isfinite(result.energy)
              & (np.abs(result.distance) <= MAX_SPEED * seconds)
              & np.all(stretch <= MAX_STRETCH, axis=1))
    return ok


def trial_score(model: Model, result: Rollout, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """(distance, energy), each (N,), as evolution scores a trial of `seconds`: the rollout's
    (fall-credited) distance and energy, both 0 where it broke free of the physics."""
    ok = stayed_physical(model, result, seconds)
    return np.where(ok, result.distance, 0.0), np.where(ok, result.energy, 0.0)


def trial_measures(model: Model, result: Rollout, seconds: float) -> dict:
    """(N,) arrays that evolution reports a trial by and styles its fitness with (see style):
    "unphysical" (not stayed_physical), "fell" (None without a fall rule), "travel" (metres, the
    whole trial's) and the style measures of the rollout (NaN if it took none); numbers are 0
    where it was unphysical."""
    ok = stayed_physical(model, result, seconds)
    style = result.style or {k: np.full(len(ok), np.nan) for k in StyleWatch.MEASURES}
    numbers = {**style, "travel": result.travel}
    return {**{k: np.where(ok, v, 0.0) for k, v in numbers.items()},
            "unphysical": ~ok, "fell": result.fell}


UPPER_SHARE = 0.5
"""Points drawn higher than this share of a model's height above its lowest point are its body:
a biped's hip and body, a quadruped's back, a crawler's hips. Feet, and knees drawn low, may."""


BODY_HEIGHT_SHARE = 0.2
"""A body point must also be drawn at least this share of the body length above the lowest
point: in a creature drawn lying flat (the test seal, inchworm and snake, 4-11% of their length
high) the upper half of its height is a few centimetres, and a back that sags onto the ground
has not fallen, so such a creature is judged by its turn alone. Every legged creature's body
points are drawn 40% of its length up or more (the crawler's hips 42%, the biped's knees 56%;
on its flat feet of before, 40%), so its rule is unchanged; 0.2 lies about halfway
(geometrically) between 11% and 40%."""


FALL_REST_S = 1.0
"""seconds a body point (upper_points) must rest on the ground before the fall rule counts it,
off it for no more than FALL_GAP_S at a time (held, let go and caught again, it still lies):
a nod of the head, hips that sag onto the ground for a stride, a back that brushes it, are not a
fall; a body sitting or lying on the ground is. With a touch counted at once, 199 of 200 random
sine drives of the untuned bug "fell" (its head nods to the ground; 156 of them by the head
first) and all 200 of the crawler's (its rear hip, 140), none by turning; the best of them
walked 0.12 and 0.13 body lengths in 20 s, and 0.66 and 2.79 with this rule (the tripod 0.76
and 2.16; issue 17, docs/benchmarks.md)."""


FALL_GAP_S = 0.2
"""seconds: the longest a body point may be off the ground within one rest (see FALL_REST_S)."""


def rest_looks(steps_per_control: int, dt: float) -> tuple[int, int]:
    """FALL_REST_S and FALL_GAP_S in control steps (looks of the fall watch) of
    `steps_per_control` physics steps of `dt` s each."""
    look_s = steps_per_control * dt
    return int(round(FALL_REST_S / look_s)), int(round(FALL_GAP_S / look_s))


def upper_points(model: Model) -> np.ndarray:
    """Indices of a model's body points (see UPPER_SHARE and BODY_HEIGHT_SHARE; none in a
    creature drawn lying flat), which touch the ground only when it has fallen or drags itself:
    the biped's champions sat on their tails and shuffled, turned too little for the tilt test
    to see."""
    y = model.points[:, 1]
    above = y - y.min()
    return np.flatnonzero((above > UPPER_SHARE * np.ptp(y))
                          & (above >= BODY_HEIGHT_SHARE * model.body_length))


def _line_lengths(state: State, first_end, second_end):
    """Lengths of the lines between flat point indices `first_end` and `second_end`."""
    x, y = state.x, state.y
    dx, dy = x.take(second_end) - x.take(first_end), y.take(second_end) - y.take(first_end)
    return np.sqrt(dx * dx + dy * dy)


class _Recorder:
    """Positions at frame times k / fps, interpolated linearly between the bracketing steps."""

    def __init__(self, fps, dt, n_steps, start: State):
        self.fps, self.dt = float(fps), dt
        n_frames = int(np.floor(n_steps * dt * self.fps + 1e-9)) + 1
        n, p = start.x.shape
        self.frames = np.empty((n_frames, n, p, 2))
        self.touch = np.empty((n_frames, n, p), dtype=bool)
        self.frames[0, ..., 0], self.frames[0, ..., 1] = start.x, start.y
        self.touch[0] = start.touch
        self.next = 1

    def add(self, s, before: State, after: State):
        t1 = (s + 1) * self.dt
        while self.next < len(self.frames):
            t = self.next / self.fps
            if t > t1 + 1e-9:
                break
            w = min(max((t - s * self.dt) / self.dt, 0.0), 1.0)
            self.frames[self.next, ..., 0] = before.x + w * (after.x - before.x)
            self.frames[self.next, ..., 1] = before.y + w * (after.y - before.y)
            self.touch[self.next] = (after if w > 0.5 else before).touch
            self.next += 1

    def result(self):
        return self.frames[:self.next], self.touch[:self.next]


def simulate_trajectory(model: Model, controller, terrain: Terrain, seconds: float, fps: float,
                        physics: PhysicsParams = PhysicsParams(),
                        control: ControlParams = ControlParams(),
                        fall_angle: float | None = None,
                        energy_weight: float | None = None,
                        style: StyleParams = StyleParams(), run=rollout) -> dict:
    """The paper's simulation mode for one individual, as a TRAJ.json dict (docs/formats.md,
    TRAJ.json).

    "distance" is how far the centre of mass went and "energy" what the network spent, both over
    the whole trial; "fitness" is what evolution would score it with this fall angle and energy
    weight and style terms (see trial_score: after a fall neither counts), None without a
    weight; "fell" says whether the fall rule saw a fall, None without one, and "fell_at" when
    (seconds), None if it did not. `run` is the rollout that simulates (numpy's;
    backend.rollout with a backend chosen for another)."""
    result = run(model, controller, [terrain], seconds, physics, control, record_fps=fps,
                 fall_angle=fall_angle)
    score = None
    if energy_weight is not None:
        # Scored as evolution scores it, the trial ending at the fall: a rollout of its own if
        # it fell (the take goes on), else the take itself, the same to the last bit.
        trial = result
        if result.fell is not None and result.fell[0]:
            trial = run(model, controller, [terrain], seconds, physics, control,
                        fall_angle=fall_angle, end_at_fall=True)
        score = float(styled_fitness(*trial_score(model, trial, seconds),
                                     trial_measures(model, trial, seconds), energy_weight,
                                     style, seconds, model.body_length)[0])
    frames = result.frames[:, 0].reshape(len(result.frames), -1)
    return {
        "fps": float(fps),
        "dt": physics.dt,
        "names": [f"p{k}" for k in range(model.n_points)],
        "frames": frames.tolist(),
        "touch": result.touch[:, 0].astype(int).tolist(),
        "terrain": terrain.points.tolist(),
        "distance": float(result.travel[0]),
        "energy": float(result.spent[0]),
        "fitness": score,
        "fell": None if result.fell is None else bool(result.fell[0]),
        "fell_at": float(result.fell_at[0]) if result.fell is not None and result.fell[0]
        else None,
    }

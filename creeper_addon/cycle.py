"""Walk cycles (issue 16): one stride (or N) of an evolved gait that loops without a hitch, the body
in place and the forward travel carried separately as root motion.

The steps (stride.py finds the stride, this module cuts and closes the loop):

1. `record` re-runs the network on flat ground, drops a warm-up and keeps every physics step
   (frames are exact states, so a point held by its sticky contact does not move at all).
2. `pose_rows` describes each step by the pose relative to the body (points minus the centre
   of mass, turned into the body's frame) and the touch sensors, and `lag_distance` gives the
   mean distance between steps any lag apart; `find_period` takes the first deep return of the
   pose above MIN_PERIOD_S and refines it to sub-step by a parabola. Two independent estimates
   check it, the same choice on the heights alone and on the touch sensors alone
   (stride.height_period, touch_period): the Cycle reports both. The loop is cut from the
   stretch of the recording whose pose repeats best for how far it moves (least repeat_share:
   make_cycle, STEADY_S), the whole recording unless a stretch repeats nearly as well.
3. `best_start` picks the start s whose window matches the window one cycle later best
   (positions and velocities of the in-place pose, touch), among loops that travel and in which
   every point moves or leaves the ground at least once.
4. `cut_cycle` samples the cycle at the animation's frame rate, splits off the root
   r(t) = x(s) + stride (t - s) / P (horizontal only: the bob and the tilt stay in the pose) and
   closes the loop by a ramp that moves each point only while it is off the ground, so that a
   planted foot stays where it is planted.

`walk_cycle` does all of it for a genome; it raises CycleError (one line, with the best match it
found) for a gait with no repeating stride, which is never turned into a loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .settings import DEFAULT_FALL_ANGLE
from .model import Model
from .physics import PhysicsParams
from .simulate import ControlParams, rollout
from .stride import (DEEP_TOLERANCE, MIN_PERIOD_S, CycleError, Recording, Stride, at_steps,
                     best_start, body_frame_pose, centre_of_mass, first_fall, height_period,
                     held_steps, multiple_miss, planted_slide, pose_rows, steady_stride,
                     touch_period)
from .terrain import flat_terrain

FORMAT = "creeper-cycle"
VERSION = 1
DEFAULT_WARMUP_S = 1.0
"""seconds dropped before the recording: a creature starts from its drawn pose at rest, 1 mm
above the ground. Not longer: the gaits do not settle (10-s windows of 50-s runs of 45
champions were confirmed alike from t = 0 to 40 s), every second of warm-up is one less of the
trial to record (see recording_seconds), and evolution's trials start on level ground too. On
48 champions, warm-ups of 0, 1, 2, 3 s gave 42/49, 47/48, 42/48, 35/47 loops confirmed."""
DEFAULT_SECONDS = 29.0
"""seconds recorded after the warm-up of a genome whose trial length is unknown: the rest of a
default 30-s trial (see recording_seconds)."""
DEFAULT_FPS = 30.0
WINDOW_S = 0.1
"""seconds on either side of s (and of s + cycle) that the start's match cost compares."""
MAX_CLOSURE_PCT = 10.0
"""A loop whose seam would jump a point further than this share (%) of the body length is no
repeating stride; it is refused rather than ramped over. Evolved gaits mix clocks of several
frequencies and never repeat exactly: a quadruped champion walking 0.7 m/s closes one stride at
6% (two at 5%), while random networks and falling gaits do not get below 15%."""
MIN_STRIDE_SHARE = 0.02
"""body lengths a stride must carry the creature forward or back: less is twitching in place."""
MAX_SLIDE_MM = 1.0
"""millimetres a planted point may move within one contact in the loop with root motion."""
FALL_MARGIN_S = 1.0
"""seconds before a fall that a loop may not use: a body tips over for a while before the fall
rule sees it down."""
MIN_MOTION_SHARE = 0.002
"""body lengths (RMS) the pose must vary by over the recording: less is standing still."""
STEADY_S = 5.0
"""seconds: the shortest stretch of the recording a stride is sought in. Evolved gaits change
their stride as they go (a crawler's period is 2.04 s for seven seconds, then 1.41 s for nine,
then 2.07 s), so that the mean over the whole recording comes back only to 79% while each
stretch comes back to 55-65% and loops at 3-6%."""
STRETCH_SHRINK = 0.75
"""each shorter stretch tried is this share of the one before, down to STEADY_S."""
STRETCH_STRIDES = 3
"""strides a stretch must hold: over less of the recording, a stride must repeat more often
than the two times the whole recording needs."""
CONFIRM_FRAMES = 1.0
"""frames: an independent estimate confirms the period when it lies this near a whole multiple
of it (issue 16). A loop neither confirms is kept, with a warning: its pose comes back, but its
heights and touch sensors do not at its period (1 of the 52 loops of 54 champions measured,
docs/benchmarks.md; refusing it would leave the animator nothing and make the check a filter)."""


@dataclass(eq=False)
class Cycle:
    """One loop of a gait at `fps`: frames[0] == frames[-1], frame_count = len(frames) - 1 frames
    per loop. Played with root motion, point k at frame f is frames[f, k] + root[f]; the next
    loop continues from root[-1] (Repeat with Offset)."""

    model_name: str
    fps: float
    strides: int
    """strides (periods) in the loop."""
    period_s: float
    """seconds of one stride (the period P), as simulated."""
    period_frames: float
    """P in frames at fps (not a whole number: the loop is resampled to frame_count frames, so
    it plays within half a frame of N·P)."""
    stride_m: float
    """metres forward (+x) the centre of mass travels per stride."""
    speed_m_s: float
    closure_error_pct: float
    """largest seam jump of any point before the loop was closed, in % of the body length."""
    match_pct: float
    """mean pose distance (RMS over points, body frame) between frames one period apart over the
    stretch the stride repeats over, in % of the body length: how periodic the gait is there."""
    slide_mm: float
    """largest distance a point held on the ground moves within one contact, root motion added,
    after closing (millimetres): 0 but for rounding, unless a point never leaves the ground."""
    start_time: float
    """simulated seconds (warm-up included) of the loop's first frame."""
    body_length: float
    frames: np.ndarray
    """(F, P, 2) metres, in place: the centre of mass starts at x = 0, y as simulated."""
    root: np.ndarray
    """(F, 2) metres: the root's travel, x from 0 to strides·stride_m evenly, y always 0."""
    touch: np.ndarray
    """(F, P) bool: the touch sensors at the step nearest each frame."""
    planted: np.ndarray
    """(F, P) bool: the point is held on the ground by its contact over every step from the
    frame before to the frame after (so it does not move between planted frames)."""
    steady_from: float = math.nan
    steady_to: float = math.nan
    """simulated seconds of the stretch of the recording the stride was found to repeat over
    (the whole recording, or the steadiest stretch of at least STEADY_S: see make_cycle)."""
    repeat_share: float = math.nan
    """match_pct as a share of the distance between unrelated frames of that stretch
    (stride.unrelated_distance): 0 for a pose that comes back exactly, near 1 for one that never
    does, whatever the size of the gait's excursion."""
    heights_period_s: float | None = None
    touch_period_s: float | None = None
    """independent estimates of the period over that stretch (stride.height_period,
    stride.touch_period), None where that signal never comes back."""

    def period_misses(self) -> tuple[float | None, float | None]:
        """Frames (at fps) between the period and the heights' and the touch sensors' estimates,
        each at the nearest whole multiple (stride.multiple_miss); None without an estimate."""
        return tuple(None if miss is None else miss * self.fps
                     for miss in (multiple_miss(self.period_s, self.heights_period_s),
                                  multiple_miss(self.period_s, self.touch_period_s)))

    def confirmed_by(self) -> list[str]:
        """The independent estimates that confirm the period within CONFIRM_FRAMES."""
        return [name for name, miss in zip(("heights", "touch sensors"), self.period_misses())
                if miss is not None and abs(miss) <= CONFIRM_FRAMES]

    def warning(self) -> str | None:
        """What to say of a loop whose period neither independent estimate confirms."""
        if self.confirmed_by():
            return None
        heights, touch = (
            "they never repeat" if miss is None
            else f"they repeat every {estimate:.3f} s, {miss:+.2f} frames from a multiple"
            for estimate, miss in zip((self.heights_period_s, self.touch_period_s),
                                      self.period_misses()))
        return (f"warning: {self.model_name}'s stride of {self.period_s:.3f} s is confirmed "
                f"neither by its heights ({heights}) nor by its touch sensors ({touch}): the "
                "gait barely repeats, so the loop may look unlike its walk; the Walk preset "
                "evolves regular gaits")

    @property
    def frame_count(self) -> int:
        return len(self.frames) - 1

    def with_root(self) -> np.ndarray:
        """(F, P, 2) metres: the frames with the root motion added back."""
        return self.frames + self.root[:, None, :]

    def summary(self) -> str:
        return (f"{self.model_name}: period {self.period_s:.3f} s = {self.period_frames:.2f} "
                f"frames at {self.fps:g} fps, stride {self.stride_m:.3f} m, speed "
                f"{self.speed_m_s:.3f} m/s, closure error {self.closure_error_pct:.2f}% of body "
                f"length ({self.strides} stride{'s' if self.strides > 1 else ''}, "
                f"{self.frame_count} frames), repeating over t = {self.steady_from:.1f}-"
                f"{self.steady_to:.1f} s; its heights repeat "
                f"{_estimate_text(self.heights_period_s, self.period_misses()[0])}, its touch "
                f"sensors {_estimate_text(self.touch_period_s, self.period_misses()[1])}")

    def to_dict(self) -> dict:
        """CYCLE.json: the loop's frames as TRAJ.json has them (one row [x0, y0, x1, y1, ...]
        per frame), the root track and the figures."""
        n = self.frames.shape[1]
        return {"format": FORMAT, "version": VERSION, "model": self.model_name,
                "fps": self.fps, "strides": self.strides, "frame_count": self.frame_count,
                "period_s": self.period_s, "period_frames": self.period_frames,
                "stride_m": self.stride_m, "speed_m_s": self.speed_m_s,
                "closure_error_pct": self.closure_error_pct, "match_pct": self.match_pct,
                "repeat_share": self.repeat_share,
                "slide_mm": self.slide_mm, "start_time": self.start_time,
                "steady_from": self.steady_from, "steady_to": self.steady_to,
                "heights_period_s": self.heights_period_s,
                "touch_period_s": self.touch_period_s,
                "body_length": self.body_length, "names": [f"p{k}" for k in range(n)],
                "frames": self.frames.reshape(len(self.frames), -1).tolist(),
                "root": self.root.tolist(), "touch": self.touch.astype(int).tolist(),
                "planted": self.planted.astype(int).tolist()}


def _estimate_text(estimate_s: float | None, miss_frames: float | None) -> str:
    """An independent estimate of the period for the summary: its seconds and its miss."""
    if estimate_s is None:
        return "never"
    return f"every {estimate_s:.3f} s ({miss_frames:+.2f} frames from a multiple)"


def record(model: Model, controller, physics: PhysicsParams = PhysicsParams(),
           control: ControlParams = ControlParams(), warmup_s: float = DEFAULT_WARMUP_S,
           seconds: float = DEFAULT_SECONDS,
           fall_angle: float = DEFAULT_FALL_ANGLE) -> Recording:
    """Run `controller` (anything with rollout's forward(inputs, t)) on flat ground for warm-up
    plus `seconds` and keep the steps after the warm-up. Falls are watched with `fall_angle` (the
    evolution default if 0: a creature on its back makes no walk cycle either way)."""
    if not (math.isfinite(warmup_s) and math.isfinite(seconds) and warmup_s >= 0
            and seconds > 0):
        raise CycleError(f"the warm-up ({warmup_s:g} s) must be >= 0 and the recording "
                         f"({seconds:g} s) longer than 0")
    dt = physics.dt
    fall_angle = fall_angle or DEFAULT_FALL_ANGLE
    result = rollout(model, controller, [flat_terrain(model)], warmup_s + seconds, physics,
                     control, record_fps=1.0 / dt, fall_angle=fall_angle)
    positions, touch = result.frames[:, 0], result.touch[:, 0]
    fell_at = None
    if result.fell is not None and result.fell[0]:
        fell = first_fall(model, positions, touch, fall_angle, dt)
        fell_at = (warmup_s + seconds) if fell is None else fell * dt
    first = int(round(warmup_s / dt))
    return Recording(dt, first * dt, positions[first:], touch[first:], fell_at)


def cut_cycle(model: Model, rec: Recording, start: int, lag: float, fps: float,
              strides: int = 1, match_pct: float = math.nan) -> Cycle:
    """The loop of `lag` steps from step `start`, sampled at `fps` (frame_count = lag·dt·fps
    rounded), root split off and closed (see the module's docstring); `match_pct` is the
    recording's, from its pose distance.

    The closing ramp: point k's mismatch Δk = pose(end) - pose(start) is taken off in proportion
    to the time point k has spent off the ground so far, so it moves only while it is in the air
    and a foot held by its sticky contact keeps its place in the world when the root's motion is
    added back; a point that never leaves the ground is ramped evenly over the loop (and slides:
    see slide_mm)."""
    frames_n = max(1, int(round(lag * rec.dt * fps)))
    u = start + np.arange(-1, frames_n + 2) * (lag / frames_n)      # one frame beyond each end
    u = np.clip(u, 0, len(rec.positions) - 1)
    positions = at_steps(rec.positions, u[1:-1])
    com_x = centre_of_mass(model, rec.positions)[:, 0]
    origin_x, end_x = com_x[start], float(at_steps(com_x, u[-2]))
    travel = end_x - origin_x
    root = np.zeros((frames_n + 1, 2))
    root[:, 0] = travel * np.arange(frames_n + 1) / frames_n
    pose = positions - root[:, None, :]
    pose[..., 0] -= origin_x
    mismatch = pose[-1] - pose[0]                                   # (P, 2)

    held = held_steps(rec)
    air = np.concatenate([np.zeros((1, model.n_points)), np.cumsum(~held, axis=0)])
    flown = at_steps(air, u[1:-1]) - at_steps(air, u[1])          # (F, P) steps in the air
    total = flown[-1]
    even = np.arange(frames_n + 1)[:, None] / frames_n
    ramp = np.where(total > 0, flown / np.where(total > 0, total, 1.0), even)
    closed = pose - ramp[..., None] * mismatch
    closed[-1] = closed[0]
    # Planted: held over every step between the frames before and after.
    planted = (air[np.ceil(u[2:]).astype(int)] - air[np.floor(u[:-2]).astype(int)]) == 0
    nearest = np.rint(u[1:-1]).astype(int)
    cycle = Cycle(model_name=model.name, fps=float(fps), strides=int(strides),
                  period_s=lag * rec.dt / strides, period_frames=lag * rec.dt * fps / strides,
                  stride_m=travel / strides, speed_m_s=travel / (lag * rec.dt),
                  closure_error_pct=100 * float(np.hypot(*mismatch.T).max()) / model.body_length,
                  match_pct=match_pct, slide_mm=0.0,
                  start_time=rec.start_time + start * rec.dt, body_length=model.body_length,
                  frames=closed, root=root, touch=rec.touch[nearest], planted=planted,
                  steady_from=rec.start_time, steady_to=rec.start_time + rec.seconds)
    cycle.slide_mm = 1000 * float(planted_slide(cycle.with_root(), planted).max())
    return cycle


def make_cycle(model: Model, rec: Recording, strides: int = 1, fps: float = DEFAULT_FPS) -> Cycle:
    """The walk cycle of a recording, or CycleError if its gait has none (see the module). Of a
    creature that falls, the loop is sought in the steps up to FALL_MARGIN_S before the fall.
    A gait whose stride does not repeat over the whole recording is sought in its stretches
    (see STEADY_S): the loop of the one whose pose repeats best (least match_pct)."""
    if not (isinstance(strides, (int, np.integer)) and not isinstance(strides, bool)
            and strides >= 1):
        raise CycleError(f"strides must be a whole number >= 1, not {strides!r}")
    if not (math.isfinite(fps) and fps > 0):
        raise CycleError(f"fps must be a number > 0, not {fps!r}")
    name, dt = model.name, rec.dt
    if rec.fell_at is None:
        return _stretch_cycle(model, rec, strides, fps)
    # A gait that walks steadily for a while and falls late has its loop in the steps before.
    steady = int(math.floor((rec.fell_at - FALL_MARGIN_S - rec.start_time) / dt))
    fell = f"{name} falls over on flat ground after {rec.fell_at:.1f} s"
    if steady * dt < 2 * MIN_PERIOD_S:
        raise CycleError(f"{fell}, so its gait has no repeating stride")
    before = rec._replace(positions=rec.positions[:steady + 1], touch=rec.touch[:steady + 1],
                          fell_at=None)
    try:
        return _stretch_cycle(model, before, strides, fps)
    except CycleError as e:
        raise CycleError(f"{fell}, and in the {steady * dt:.1f} s before: {e}") from None


def _stretch_cycle(model: Model, rec: Recording, strides: int, fps: float) -> Cycle:
    """make_cycle of a recording in which the creature does not fall (see _steadiest_loop), with
    the independent estimates of its period over the stretch it repeats in (chosen without
    them, so that they stay a check)."""
    cycle = _steadiest_loop(model, rec, strides, fps)
    first = int(round((cycle.steady_from - rec.start_time) / rec.dt))
    last = int(round((cycle.steady_to - rec.start_time) / rec.dt))
    steady = rec._replace(positions=rec.positions[first:last + 1],
                          touch=rec.touch[first:last + 1])
    min_lag = int(math.ceil(MIN_PERIOD_S / rec.dt))
    heights, touch = height_period(steady, min_lag), touch_period(steady, min_lag)
    cycle.heights_period_s = None if heights is None else heights * rec.dt
    cycle.touch_period_s = None if touch is None else touch * rec.dt
    return cycle


def _steadiest_loop(model: Model, rec: Recording, strides: int, fps: float) -> Cycle:
    """The loop of a recording in which the creature does not fall: of the whole recording or of
    the stretch whose pose repeats best (least repeat_share), whichever repeats better by more
    than DEEP_TOLERANCE, and on a near tie the one whose stride fits STRETCH_STRIDES times in
    it (the whole recording's refusal if neither loops).

    repeat_share, not match_pct: a stretch in which the creature moves less has a smaller
    match_pct whether or not it repeats. And the whole recording competes with its stretches
    even when its stride fits in it many times: an evolved gait drifts, so that over 20 s its
    loop is often a compromise between strides (on the 41 looping champions of
    docs/benchmarks.md, 28 periods were within a frame of an independent estimate that way,
    31 this way at the same 20 s)."""
    pose = body_frame_pose(model, rec.positions)
    motion = float(np.sqrt(pose.var(axis=0).sum(axis=-1).mean())) / model.body_length
    if motion < MIN_MOTION_SHARE:
        raise CycleError(f"{model.name} stands still on flat ground (its pose varies by "
                         f"{100 * motion:.2g}% of its body length): no stride to loop")
    rows = pose_rows(model, rec)
    try:
        whole, refusal = steady_stride(model, rec, rows), None
    except CycleError as e:
        whole, refusal = None, e
    steps = len(rec.positions) - 1
    length = int(STRETCH_SHRINK * steps)
    stretches = []
    while length * rec.dt >= STEADY_S:
        starts = np.linspace(0, steps - length, int(math.ceil(4 * (steps - length) / length)) + 1)
        for first in np.rint(starts).astype(int):
            stretch = rec._replace(positions=rec.positions[first:first + length + 1],
                                   touch=rec.touch[first:first + length + 1],
                                   start_time=rec.start_time + first * rec.dt)
            try:
                stretches.append(steady_stride(model, stretch, rows[first:first + length + 1],
                                         STRETCH_STRIDES))
            except CycleError:
                continue
        length = int(STRETCH_SHRINK * length)
    # The stride's preference, whatever the strides per cycle, so that 1 and N strides loop the
    # same stretch wherever both can. A near tie goes to the loop whose stride its recording
    # holds STRETCH_STRIDES times: a whole-recording return that fits fewer times is often a run
    # of strides (6.5-13 s holding 10-25 steps) that repeats barely better than a stretch's one.
    ranked = [(s.repeat_share, k, s) for k, s in enumerate(stretches)]
    if whole is not None:
        holds = STRETCH_STRIDES * whole.period <= steps
        ranked.append((whole.repeat_share / (1 + DEEP_TOLERANCE) if holds
                       else whole.repeat_share * (1 + DEEP_TOLERANCE), -1, whole))
    for _, _, stride in sorted(ranked, key=lambda r: r[:2]):
        try:
            return _steady_cycle(model, stride, strides, fps)
        except CycleError as e:
            if stride is whole:
                refusal = e
    if steps * STRETCH_SHRINK * rec.dt < STEADY_S:
        raise refusal
    raise CycleError(f"{refusal}; nor in any stretch of {STEADY_S:g} s or more") from None


def _steady_cycle(model: Model, stride: Stride, strides: int, fps: float) -> Cycle:
    """The loop of `strides` of a stride in its stretch, refused unless it fits in it and keeps
    every rule of the module."""
    rec, period, match = stride.rec, stride.period, stride.match
    name, scale, dt = model.name, model.body_length, rec.dt
    # The stride's repeats are the period's to show; a loop of several strides need only fit
    # once (with its windows), so that 1 and N strides per cycle loop the same stride.
    lag = strides * period
    window = int(round(WINDOW_S / dt))
    if math.ceil(lag) + 2 * window >= len(rec.positions) - 1:
        raise CycleError(f"{name}: the recording of {rec.seconds:g} s is shorter than a "
                         f"cycle of {strides} x {period * dt:.2f} s and {WINDOW_S:g} s either "
                         f"side (best match {period * dt:.2f} s apart, {100 * match:.1f}% of "
                         "body length): record longer")
    start = best_start(model, rec, lag, window, strides * MIN_STRIDE_SHARE * scale)
    if start.step < 0 and start.most_travel < strides * MIN_STRIDE_SHARE * scale:
        raise CycleError(f"{name} twitches in place: at most {start.most_travel / strides:.4f} m "
                         f"per stride of {period * dt:.2f} s (a walk needs "
                         f"{MIN_STRIDE_SHARE * scale:.4f} m)")
    if start.step < 0:
        raise CycleError(f"{name}: wherever a loop of {strides} x {period * dt:.2f} s travels, "
                         f"point {', '.join(map(str, np.flatnonzero(start.stuck)))} stays on the "
                         "ground through all of it, so the loop would drag it: a foot that steps "
                         "once in several strides needs as many strides per cycle")
    cycle = cut_cycle(model, rec, start.step, lag, fps, strides, 100 * match)
    cycle.repeat_share = stride.repeat_share
    if cycle.closure_error_pct > MAX_CLOSURE_PCT:
        raise CycleError(f"{name}: no repeating stride (best match: a period of "
                         f"{cycle.period_s:.2f} s from t = {cycle.start_time:.2f} s, whose loop "
                         f"would jump by {cycle.closure_error_pct:.1f}% of body length at its "
                         f"seam; a loop needs at most {MAX_CLOSURE_PCT:g}%)")
    if cycle.slide_mm > MAX_SLIDE_MM:
        slide = planted_slide(cycle.with_root(), cycle.planted)
        dragged = np.flatnonzero(1000 * slide > MAX_SLIDE_MM)
        raise CycleError(f"{name}: point {', '.join(map(str, dragged))} stays on the ground "
                         f"through the whole stride of {cycle.period_s:.2f} s, so the loop would "
                         f"drag it {cycle.slide_mm:.1f} mm (a planted point may slide "
                         f"{MAX_SLIDE_MM:g} mm): a foot that steps once in several strides "
                         "needs as many strides per cycle")
    return cycle


def recording_seconds(genome, warmup_s: float = DEFAULT_WARMUP_S) -> float:
    """The seconds walk_cycle records after `warmup_s` by default: the rest of the genome's
    trial (DEFAULT_SECONDS if it has none). Not beyond: evolution never saw what its gait does
    after that (a biped evolved in 10-s trials falls at 11 s). The longer the recording, the
    more stretches to find a steady stride in: on the 43 champions of docs/benchmarks.md, 31 of
    41 loops from 20 s (after 3 s) had a period within a frame of an independent estimate, 32-43
    of 43 from the rest of a 30-s trial after 3, 2, 1 or 0 s (which stretches there are decides
    a few)."""
    trial = genome.settings.get("seconds")
    if not (isinstance(trial, (int, float)) and math.isfinite(trial)):
        return DEFAULT_SECONDS
    if trial <= warmup_s:
        raise CycleError(f"the genome was evolved in trials of {trial:g} s, no longer than the "
                         f"warm-up of {warmup_s:g} s: give the seconds to record")
    return float(trial) - warmup_s


def walk_cycle(model: Model, genome, strides: int = 1, warmup_s: float = DEFAULT_WARMUP_S,
               seconds: float | None = None, fps: float = DEFAULT_FPS) -> Cycle:
    """The walk cycle of a genome (genome.Genome) on flat ground, in its own physics and control
    settings; CycleError if its gait has none. `seconds` recorded after the warm-up default to
    recording_seconds(genome, warmup_s)."""
    if seconds is None:
        seconds = recording_seconds(genome, warmup_s)
    rec = record(model, genome.controller(1), genome.physics, genome.control, warmup_s, seconds,
                 genome.fall_angle)
    return make_cycle(model, rec, strides, fps)

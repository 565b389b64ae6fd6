"""The compiled backend (issue 18): simulate.rollout as numba-compiled loops, no Python per step.

`rollout` takes and returns what simulate.rollout does. The plan's constants (physics.Body, StepPlan,
TerrainBatch, the network's decoded genes) are made by the numpy code, once per rollout, so both
backends start from the same numbers; then one compiled call runs every individual, one after the
other, through all its steps: the fall watch, the style watch's samples (kernel_numba_style, into
a style.StyleWatch that finishes them) and the controller (eqs. 6-13) at each control step, the
physics step (kernel_numba_step) at every step, and the recording of frames when asked.

Same equations in the same order as the numpy backend, and the same functions: eq. 12's tanh is
numpy's own loop (kernel_numba_math.numpy_tanh_loop; numpy's SIMD tanh and the C library's differ
in the last bit for one input in five), exp, cos and atan2 are the C library's, as numpy's are on
the machines measured. So the backends agree bit for bit there (tests/test_backend.py), and to
rounding where numpy's tanh loop cannot be reached (EXACT_TANH False) or numpy has its own exp or
cos (AVX-512 machines). Importing this module imports numba; see backend for when that happens.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernel_numba_step as kstep
from . import kernel_numba_style as kstyle
from .controller import Network
from .kernel_numba_math import (jit, maximum, minimum, numpy_tanh_loop, pairwise_sum,
                                tanh_in_place, uncounted)
from .physics import Body, PhysicsParams, State, StepPlan, initial_state
from .simulate import ControlParams, Rollout, check_end_at_fall, rest_looks, upper_points
from .style import StyleWatch, drawn_about_centre
from .terrain import Terrain, TerrainBatch


_TANH_LOOP = numpy_tanh_loop()
EXACT_TANH = bool(_TANH_LOOP[0])
"""Whether the compiled controller found numpy's tanh (then the backends agree bit for bit)."""


def rollout(model, controller, terrains: list[Terrain], seconds: float,
            physics: PhysicsParams = PhysicsParams(), control: ControlParams = ControlParams(),
            record_fps: float | None = None, fall_angle: float | None = None,
            end_at_fall: bool = False) -> Rollout:
    """simulate.rollout, compiled; `controller` is a controller.Network or None. With
    `end_at_fall`, an individual's rollout stops at its fall."""
    check_end_at_fall(end_at_fall, record_fps)
    if controller is not None and not isinstance(controller, Network):
        raise TypeError("the numba backend runs controller.Network controllers only, not "
                        f"{type(controller).__name__}")
    body = Body(model)
    ground = TerrainBatch(terrains)
    n = ground.n
    plan = StepPlan(body, 1, physics)
    state = initial_state(body, ground, physics)
    dt = physics.dt
    n_steps = int(round(seconds / dt))
    steps_per_control = max(1, int(round(1.0 / (control.rate_hz * dt))))
    motion = np.ascontiguousarray(state.motion)
    target = state.target_length.copy()
    contact, normal = state.contact.copy(), np.ascontiguousarray(state.contact_normal)
    contact_line, contact_u = state.contact_line.astype(np.int64), state.contact_u.copy()
    n_frames = int(np.floor(n_steps * dt * float(record_fps) + 1e-9)) + 1 if record_fps else 1
    frames = np.zeros((n_frames, n, body.n_points, 2))
    touch = np.zeros((n_frames, n, body.n_points), dtype=np.bool_)
    results = np.zeros((6, n))      # distance, travel, energy, spent, fell (1.0), fell at
    watch = StyleWatch(body, n, control.rate_hz, seconds)
    style, style_work = _style(watch, n, body.n_points)
    recorded = _run(motion, target, contact, normal, contact_line, contact_u,
                    _physics(body, plan, physics), _ground(ground), _self_pairs(body, plan),
                    _network(controller, n), _control(body, controller, control),
                    _fall(body, fall_angle, end_at_fall, *rest_looks(steps_per_control, dt)),
                    (bool(watch.on), watch.every, style, style_work, _style_counts(watch, n)),
                    n_steps, steps_per_control, (float(record_fps or 0.0), frames, touch),
                    results)
    final = State(motion=motion, target_length=target, contact=contact, contact_normal=normal,
                  contact_line=contact_line.astype(np.intp), contact_u=contact_u)
    distance, travel, energy, spent, fell, fell_share = results
    watched = bool(fall_angle) and body.mass.sum() > 0
    fell, fell_at = (fell > 0, fell_share * seconds) if watched else (None, None)
    frames, touch = (frames[:recorded], touch[:recorded]) if record_fps else (None, None)
    return Rollout(distance, travel, energy, spent, final, frames, touch, fell, fell_at,
                   watch.result(n))


def ready() -> bool:
    """Whether the kernel is compiled, or loaded from the cache, in this process."""
    return bool(_run.overloads)


def cached() -> bool:
    """Whether the compile cache holds the kernel for this machine, so that the first rollout
    loads it instead of compiling (every rollout has the one signature, see tests)."""
    try:
        index = _run._cache._cache_file._load_index()
        magic = _run.targetctx.codegen().magic_tuple()
    except Exception:       # numba's cache keeps its index its own way: say "not cached"
        return False
    return any(key[1] == magic for key in index)


def _physics(body: Body, plan: StepPlan, params: PhysicsParams) -> tuple:
    # physics.line_share of a line as if both its ends were free, the same division, made once.
    w = plan.line_inv_mass
    share_all = (w > 0) / np.maximum(w, 1e-300)
    # Indices unsigned (here and in _control): numba wraps a signed one around if negative, at
    # every gather.
    return (body.line_i.astype(np.uint64), body.line_j.astype(np.uint64), body.movable.copy(),
            body.inv_mass.astype(np.float64), share_all, plan.gravity_impulse[1].copy(),
            plan.gain.copy(),
            plan.error_high.copy(), plan.brake_gain.astype(np.float64),
            float(plan.velocity_kept), float(plan.dt), float(plan.half_dt),
            float(plan.turn_limit2), bool(params.self_collision), float(params.friction))


def _ground(g: TerrainBatch) -> tuple:
    return (g.xs, g.ys, g.first_segment.astype(np.int64), g.cell_top_near,
            np.ascontiguousarray(g.segments), float(g.x0), float(g.inv_cell), int(g.n_cells),
            float(g.reach), int(g.segments_per_cell))


def _self_pairs(body: Body, plan: StepPlan) -> np.ndarray:
    """(P, L): which point self-collision tests against which line, as the plan pairs them."""
    pairs = np.zeros((body.n_points, body.line_i.size), dtype=np.bool_)
    if plan.self_contact is not None:
        pairs[plan.self_contact.pair_p, plan.self_contact.pair_line] = True
    return pairs


def _layer(layer, n: int) -> tuple:
    """A controller layer as (weights (N, J, K), kind (N, K), constants (N, K, 4)): each neuron's
    transfer function (0-4: eqs. 9-13) and the constants the layer computed for it; the weights
    of one input to every neuron side by side, so that _neurons adds them in SIMD."""
    n_in, k, _ = layer.weights.shape
    kind = np.zeros(k * n, dtype=np.int64)
    constants = np.zeros((k * n, 4))
    for eq, (chosen, *values) in enumerate((layer.eq9, layer.eq10, layer.eq11, layer.eq12,
                                           layer.eq13)):
        kind[chosen] = eq
        for c, v in enumerate(values):
            constants[chosen, c] = v
    return (np.ascontiguousarray(layer.weights.transpose(2, 0, 1)),
            np.ascontiguousarray(kind.reshape(k, n).T),
            np.ascontiguousarray(constants.reshape(k, n, 4).transpose(1, 0, 2)))


def _network(controller, n: int) -> tuple:
    if controller is None:
        empty = (np.zeros((n, 0, 0)), np.zeros((n, 0), dtype=np.int64), np.zeros((n, 0, 4)))
        return empty + empty + (_TANH_LOOP,)
    if controller.n != n:
        raise ValueError(f"the network drives {controller.n} individuals, the terrains {n}")
    return _layer(controller.hidden, n) + _layer(controller.output, n) + (_TANH_LOOP,)


def _control(body: Body, controller, control: ControlParams) -> tuple:
    muscles = body.muscle_lines
    rest = body.rest_length[muscles]
    return (controller is not None and len(muscles) > 0, body.line_i[muscles].astype(np.uint64),
            body.line_j[muscles].astype(np.uint64), muscles.astype(np.uint64), rest,
            control.min_ratio * rest, control.max_ratio * rest,
            (control.max_ratio - 1.0) * rest, control.max_delta * rest,
            float(control.length_filter))


def _fall(body: Body, fall_angle, end_at_fall: bool, rest: int, gap: int) -> tuple:
    total = body.mass.sum()
    watched = bool(fall_angle) and bool(total > 0)
    return (watched, math.radians(fall_angle) if fall_angle else 0.0,
            body.mass.astype(np.float64), float(total),
            np.ascontiguousarray(drawn_about_centre(body) if total > 0 else body.model.points,
                                 dtype=np.float64),
            upper_points(body.model).astype(np.int64), bool(end_at_fall) and watched,
            np.int64(rest), np.int64(gap))


def _style(watch: StyleWatch, n: int, n_points: int) -> tuple:
    """The watch's running sums and constants, and one individual's working arrays (see
    kernel_numba_style); of no length where the watch is off (a body without mass)."""
    if watch.on:
        sums = (watch.tilt_sum, watch.tilt_max, watch.closure_sum, watch.jerk_sum,
                watch.lags.astype(np.int64), float(watch.warmup), float(watch.h ** 3))
    else:
        sums = (np.zeros(n), np.zeros(n), np.zeros((0, n)), np.zeros(n),
                np.zeros(0, dtype=np.int64), 0.0, 1.0)
    lags = sums[4]
    work = (np.zeros((int(lags.max(initial=0)) + 1, n_points, 2)), np.zeros((4, 2)),
            np.zeros(2 * n_points), np.zeros(3, dtype=np.int64), np.zeros(lags.size))
    return sums, work


def _style_counts(watch: StyleWatch, n: int) -> tuple:
    """The watch's per-individual counts, which each individual's rollout fills in its row."""
    if watch.on:
        return watch.count, watch.jerk_count, watch.closure_count
    return (np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64), np.zeros((0, n)))


@jit
def _run(motion, target, contact, normal, contact_line, contact_u, phys, ground, self_pairs,
         net, ctrl, fall, style, n_steps, steps_per_control, record, results):
    """Every individual's whole rollout; the number of frames recorded."""
    n_points, n_lines = motion.shape[2], target.shape[1]
    # The step's working arrays (kernel_numba_step.step), and the self-contact's.
    contact_scratch = (np.empty((3, 2, n_points)), np.empty((2, n_points)),
                       np.empty((2, n_points)), np.empty((4, n_points)), np.empty((4, n_lines)),
                       np.empty(n_lines, dtype=np.bool_))
    scratch = (np.empty((4, n_points)), np.empty((2, n_points)), np.empty(n_points),
               np.empty(n_points, dtype=np.bool_), np.empty((9, n_lines)),
               np.full(n_points, -1), contact_scratch)
    recorded = 1
    for n in range(motion.shape[1]):
        recorded = _rollout_one(n, motion, target, contact, normal, contact_line, contact_u,
                                phys, ground, self_pairs, scratch, net, ctrl, fall, style,
                                n_steps, steps_per_control, record, results)
    return recorded


@jit
def _rollout_one(n, motion, target, contact, normal, contact_line, contact_u, phys, ground,
                 self_pairs, scratch, net, ctrl, fall, style, n_steps, steps_per_control, record,
                 results):
    """simulate.rollout's loop for individual n; results[:, n] = distance, travel, energy,
    spent, fell, the share of the trial gone by when it fell (NaN: it did not); the style
    watch's sums (kernel_numba_style) in its row n."""
    (driven, first_end, second_end, muscles, rest, low, high, length_scale, delta_scale,
     length_filter) = ctrl
    watch, max_tilt, mass, mass_total, drawn, upper, ends, fall_rest, fall_gap = fall
    fps, frames, touch = record
    styled, style_every, style_sums, style_work, style_counts = style
    kstyle.start(style_work)
    dt = phys[10]
    n_points, n_muscles = motion.shape[2], muscles.size
    weighted = np.empty(n_points)
    filtered = np.empty(n_muscles)
    _muscle_lengths(n, motion, first_end, second_end, filtered)
    measured = np.empty(n_muscles)
    inputs = np.empty(2 * n_muscles + n_points)
    hidden = np.empty(net[0].shape[2])
    out, previous_out = np.empty(n_muscles), np.empty(n_muscles)
    have_previous = False
    energy = spent = fall_distance = 0.0
    fell_share = math.nan
    start_x = kstyle.centre_of_mass(n, motion, 0, mass, mass_total, weighted)
    standing = True
    rest_from = np.zeros(upper.size, dtype=np.int64)     # simulate.FallWatch's
    last_on = np.full(upper.size, -1 - fall_gap, dtype=np.int64)
    touch_before = np.empty(n_points, dtype=np.bool_)
    widest = max(hidden.size, n_muscles)
    tanh = (np.empty(widest), np.empty(widest, dtype=np.int64), net[6],
            np.empty(5, dtype=np.int64), np.empty(widest))
    if fps > 0:
        for p in range(n_points):
            frames[0, n, p, 0], frames[0, n, p, 1] = motion[0, n, p], motion[1, n, p]
            touch[0, n, p] = contact[n, p] or contact_line[n, p] >= 0
    next_frame = np.int64(1)     # not a literal, which would compile _record twice
    for s in range(n_steps):
        control_step = s % steps_per_control == 0
        if watch and control_step and standing:
            fell = abs(kstyle.tilt(n, motion, mass, mass_total, drawn, weighted)) > max_tilt
            look = s // steps_per_control
            for k in range(upper.size):
                if contact[n, upper[k]]:
                    if look - last_on[k] > fall_gap + 1:
                        rest_from[k] = look
                    last_on[k] = look
                    fell = fell or look - rest_from[k] >= fall_rest
            if fell:
                stood = s / n_steps
                fall_distance = (kstyle.centre_of_mass(n, motion, 0, mass, mass_total, weighted)
                                 - start_x) * stood
                fell_share = stood
                standing = False
                if ends:
                    break
        if styled and control_step and (s // steps_per_control) % style_every == 0:
            kstyle.look(n, motion, mass, mass_total, drawn, weighted, s * dt, style_sums,
                        style_work)
        if driven and control_step:
            _muscle_lengths(n, motion, first_end, second_end, measured)
            for m in range(n_muscles):
                new_filtered = filtered[m] + length_filter * (measured[m] - filtered[m])
                inputs[m] = (new_filtered - rest[m]) / length_scale[m]
                inputs[n_muscles + m] = (new_filtered - filtered[m]) / delta_scale[m]
                filtered[m] = new_filtered
            for p in range(n_points):
                on = contact[n, p] or contact_line[n, p] >= 0
                inputs[2 * n_muscles + p] = 1.0 if on else 0.0
            time_s = s * dt
            _neurons(net[0], net[1], net[2], n, inputs, time_s, hidden, tanh)
            _neurons(net[3], net[4], net[5], n, hidden, time_s, out, tanh)
            if have_previous:
                # Summed over the muscles in their order, as simulate.rollout's sum_in_order.
                step_energy = abs(out[0] - previous_out[0])
                for m in range(1, n_muscles):
                    step_energy += abs(out[m] - previous_out[m])
                spent += step_energy
                energy += step_energy * (1.0 if standing else 0.0)
            have_previous = True
            for m in range(n_muscles):
                previous_out[m] = out[m]
                moved = target[n, muscles[m]] + out[m] * delta_scale[m]
                target[n, muscles[m]] = minimum(maximum(moved, low[m]), high[m])
        if fps > 0:
            for p in range(n_points):
                touch_before[p] = contact[n, p] or contact_line[n, p] >= 0
        kstep.step(n, motion, target, contact, normal, contact_line, contact_u, phys, ground,
                   self_pairs, scratch)
        if fps > 0:
            next_frame = _record(n, s, dt, fps, scratch[0], motion, contact, contact_line,
                                 touch_before, frames, touch, next_frame)
    travel = kstyle.centre_of_mass(n, motion, 0, mass, mass_total, weighted) - start_x
    results[0, n] = travel if standing else fall_distance
    results[1, n] = travel
    results[2, n] = energy
    results[3, n] = spent
    results[4, n] = 0.0 if standing else 1.0
    results[5, n] = fell_share
    if styled:
        count, jerk_count, closure_count = style_counts
        counts, lag_count = style_work[3], style_work[4]
        count[n], jerk_count[n] = counts[0], counts[2]
        for m in range(lag_count.size):
            closure_count[m, n] = lag_count[m]
    return next_frame


@uncounted
def _neurons(weights, kind, constants, n, x, time_s, out, tanh):
    """controller._Layer for individual n: the normalised weighted sum (in input order), the
    transfer function its genes chose (eqs. 9-13), clipped to [-1, 1] (eq. 6). The tanh of
    eq. 12 is numpy's own (see kernel_numba_math.numpy_tanh_loop), on all such neurons at once."""
    values, which, loop, frame, sums = tanh
    n_in, n_neurons = weights.shape[1], weights.shape[2]
    # Every neuron's sum in input order, as numpy adds them; the neurons side by side, so that
    # their chains of additions overlap instead of waiting each for its last.
    for k in range(n_neurons):
        sums[k] = weights[n, 0, k] * x[0]
    for j in range(1, n_in):
        for k in range(n_neurons):
            sums[k] += weights[n, j, k] * x[j]
    count = np.int64(0)          # not a literal: see _rollout_one's next_frame
    for k in range(n_neurons):
        u = sums[k]
        eq = kind[n, k]
        c0, c1, c2 = constants[n, k, 0], constants[n, k, 1], constants[n, k, 2]
        if eq == 0:
            v = u * c0 + c1
        elif eq == 1:
            v = 1.0 - math.exp(minimum(maximum(u * c0, -30.0), 30.0))
        elif eq == 2:
            v = 1.0 if u > c0 else (-1.0 if u < c1 else -0.0)
        elif eq == 3:
            values[count], which[count] = u * c1 + c2, k
            count += 1
            continue
        else:
            v = c0 * math.cos(c1 * time_s + c2) + constants[n, k, 3]
        out[k] = minimum(maximum(v, -1.0), 1.0)
    tanh_in_place(values, count, loop, frame)
    for m in range(count):
        k = which[m]
        out[k] = minimum(maximum(constants[n, k, 0] * values[m], -1.0), 1.0)


@uncounted
def _muscle_lengths(n, motion, first_end, second_end, out):
    for m in range(first_end.size):
        dx = motion[0, n, second_end[m]] - motion[0, n, first_end[m]]
        dy = motion[1, n, second_end[m]] - motion[1, n, first_end[m]]
        out[m] = math.sqrt(dx * dx + dy * dy)


@uncounted
def _record(n, s, dt, fps, before, motion, contact, contact_line, touch_before, frames, touch,
            next_frame):
    """simulate._Recorder.add: the frames at k / fps up to this step's end, blended linearly."""
    t1 = (s + 1) * dt
    while next_frame < frames.shape[0]:
        t = next_frame / fps
        if t > t1 + 1e-9:
            break
        w = min(max((t - s * dt) / dt, 0.0), 1.0)
        for p in range(motion.shape[2]):
            for c in range(2):
                frames[next_frame, n, p, c] = before[c, p] + w * (motion[c, n, p] - before[c, p])
            touch[next_frame, n, p] = ((contact[n, p] or contact_line[n, p] >= 0) if w > 0.5
                                       else touch_before[p])
        next_frame += 1
    return next_frame

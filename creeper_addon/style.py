"""Fitness with style (issue 17, not in the paper): a target speed instead of "as far as
possible", and penalties for a tilted body, a stride that does not repeat and a jerky centre of
mass; and the measures behind them, taken during the rollout for the whole batch at once
(StyleWatch), which also tell the user why a generation scores nothing (summarize, diagnosis).

Every weight is 0 by default: then the fitness is eq. 14's, bit for bit (styled_fitness).
The formulas are in docs/equations.md ("Style terms")."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .ga import elite_indices
from .params import Params
from .physics import Body, State

SAMPLE_HZ = 10.0
"""Rate at which the style measures sample the bodies (every k-th control step, k =
round(control rate / SAMPLE_HZ), at least 1): fast enough for a 2 Hz bob, slow enough that the
jerk reads the gait, not each foot's impact."""
WARMUP_S = 1.0
"""Seconds at the start (at most a quarter of the trial) the stride and jerk measures skip: the
drop from the drawn pose onto the ground is no gait."""
STRIDE_S = (0.5, 3.0)
"""Shortest and longest stride period (s) the regularity measure tries; a faster stride repeats
at a multiple of its period."""
STANDARD_GRAVITY = 9.81
"""m/s²: jerk is measured in units of sqrt(g³ / L), the jerk scale of a body of length L under
this gravity (whatever the run's gravity), so the same weight suits small and large creatures."""
MAX_EXPONENT = 50.0
SPEED_UNITS = ("metres", "bodies")
"""target_speed in m/s, or in body lengths (model.body_length) per second."""


@dataclass(frozen=True)
class StyleParams(Params):
    target_speed: float = 0.0
    """forward speed v to match (0: off, eq. 14's "as far as possible"), in speed_unit."""
    speed_unit: str = "metres"
    """"metres" (m/s) or "bodies" (body lengths per second)."""
    upright_weight: float = 0.0
    """w_u: the distance term is divided by e per 1/w_u radians of mean tilt."""
    regularity_weight: float = 0.0
    """w_r: ... per 1/w_r body lengths of closure error."""
    smoothness_weight: float = 0.0
    """w_s: ... per 1/w_s units (sqrt(g³/L)) of rms jerk."""

    MAX_WEIGHT = 100.0
    MAX_SPEED = 100.0

    @classmethod
    def from_dict(cls, d: dict):
        # Params.from_dict takes numbers and flags only: the unit is checked here.
        if not isinstance(d, dict):
            raise ValueError(f"must be an object, not {d!r}")
        unit = d.get("speed_unit", "metres")
        if unit not in SPEED_UNITS:
            raise ValueError(f"speed_unit must be one of {', '.join(SPEED_UNITS)}, not {unit!r}")
        numbers = super().from_dict({k: v for k, v in d.items() if k != "speed_unit"})
        return replace(numbers, speed_unit=unit)

    def check(self) -> None:
        if self.speed_unit not in SPEED_UNITS:
            raise ValueError(f"speed_unit must be one of {', '.join(SPEED_UNITS)}, "
                             f"not {self.speed_unit!r}")
        if not (0.0 <= self.target_speed <= self.MAX_SPEED):
            raise ValueError(f"target_speed {self.target_speed} must be from 0 to "
                             f"{self.MAX_SPEED:g}")
        for name in ("upright_weight", "regularity_weight", "smoothness_weight"):
            if not (0.0 <= getattr(self, name) <= self.MAX_WEIGHT):
                raise ValueError(f"{name} {getattr(self, name)} must be from 0 to "
                                 f"{self.MAX_WEIGHT:g}")

    def target_m_s(self, body_length: float) -> float:
        return self.target_speed * (body_length if self.speed_unit == "bodies" else 1.0)

    @property
    def on(self) -> bool:
        return bool(self.target_speed or self.upright_weight or self.regularity_weight
                    or self.smoothness_weight)


def tilt(state: State, mass, drawn) -> np.ndarray:
    """(N,) radians: each body's turn from its drawn pose, the rotation that best maps the drawn
    points (`drawn`, (P, 2) about their centre of mass) onto the present ones (2D Procrustes,
    weighted by mass): a walker stays within a few tens of degrees, a creature on its face or
    its back is near ±90° or 180°."""
    # Row sums, not matrix products: their order of additions never depends on the batch.
    total = mass.sum()
    rx = state.x - ((state.x * mass).sum(axis=1) / total)[:, None]
    ry = state.y - ((state.y * mass).sum(axis=1) / total)[:, None]
    across = ((drawn[:, 0] * ry - drawn[:, 1] * rx) * mass).sum(axis=1)
    along = ((drawn[:, 0] * rx + drawn[:, 1] * ry) * mass).sum(axis=1)
    return np.arctan2(across, along)


def drawn_about_centre(body: Body) -> np.ndarray:
    """(P, 2) the drawn points about their centre of mass, as tilt takes them."""
    centre = (body.mass[:, None] * body.model.points).sum(axis=0) / body.mass.sum()
    return body.model.points - centre


class StyleWatch:
    """The style measures of a batch of `n`, sampled at SAMPLE_HZ while it runs and kept as
    running sums (memory does not grow with the trial): mean and worst |tilt|, the stride's
    closure error and the centre of mass's rms jerk. `look` on every control step; `result`
    at the end. Each individual keeps its own counts, so that one whose trial ended (it fell, see
    simulate.rollout's end_at_fall) is measured over the samples it lived."""

    MEASURES = ("tilt", "worst_tilt", "closure", "jerk")

    def __init__(self, body: Body, n: int, control_hz: float, seconds: float):
        self.on = body.mass.sum() > 0
        self.every = max(1, int(round(control_hz / SAMPLE_HZ)))
        self.h = self.every / control_hz
        self.warmup = min(WARMUP_S, seconds / 4)
        self.looks = 0
        self.count = np.zeros(n, dtype=np.int64)
        if not self.on:
            return
        self.mass, self.total = body.mass, body.mass.sum()
        self.drawn = drawn_about_centre(body)
        self.length = body.model.body_length or 1.0
        self.tilt_sum, self.tilt_max = np.zeros(n), np.zeros(n)
        lags = np.arange(int(math.ceil(STRIDE_S[0] / self.h)),
                         int(math.floor(STRIDE_S[1] / self.h)) + 1)
        self.lags = lags[lags > 0]
        self.poses = np.zeros((int(self.lags.max(initial=0)) + 1, n, body.n_points, 2))
        self.closure_sum = np.zeros((len(self.lags), n))
        self.closure_count = np.zeros((len(self.lags), n))
        self.centres = np.zeros((4, n, 2))
        self.jerk_sum, self.jerk_count = np.zeros(n), np.zeros(n, dtype=np.int64)
        self.steady = 0          # samples taken after the warm-up

    def look(self, state: State, t: float, live=True) -> None:
        """Sample the bodies at time t (s) if this control step is one of every k-th; only those
        `live` ((N,) bool) add to their sums."""
        self.looks += 1
        if not self.on or (self.looks - 1) % self.every:
            return
        live = np.broadcast_to(live, self.count.shape)
        angle = np.abs(tilt(state, self.mass, self.drawn))
        np.add(self.tilt_sum, angle, out=self.tilt_sum, where=live)
        np.maximum(self.tilt_max, angle, out=self.tilt_max, where=live)
        self.count += live
        if t < self.warmup:
            return
        with np.errstate(all="ignore"):
            centre = np.stack([(state.x * self.mass).sum(axis=1),
                               (state.y * self.mass).sum(axis=1)], axis=1) / self.total
            pose = np.stack([state.x, state.y], axis=2) - centre[:, None, :]
            k = self.steady
            ring = len(self.poses)
            ready = self.lags <= k
            if ready.any():
                past = self.poses[(k - self.lags[ready]) % ring]
                squares = ((pose[None] - past) ** 2).sum(axis=(2, 3))
                self.closure_sum[ready] += np.where(live, squares, 0.0)
                self.closure_count[ready] += live
            self.poses[k % ring] = pose
            c = self.centres
            c[k % 4] = centre
            if k >= 3:
                jerk = (c[k % 4] - 3 * c[(k - 1) % 4] + 3 * c[(k - 2) % 4] - c[(k - 3) % 4]
                        ) / self.h ** 3
                np.add(self.jerk_sum, (jerk ** 2).sum(axis=1), out=self.jerk_sum, where=live)
                self.jerk_count += live
        self.steady += 1

    def result(self, n: int) -> dict:
        """(N,) arrays: "tilt", "worst_tilt" (radians), "closure" (body lengths), "jerk" (units
        of sqrt(g³/L)); 0 where nothing could be measured (a trial too short, no mass)."""
        zeros = np.zeros(n)
        if not self.on:
            return dict.fromkeys(self.MEASURES, zeros)
        with np.errstate(all="ignore"):
            measured = self.closure_count > 0
            # The lags an individual never measured cannot be its best.
            mean_sq = np.where(measured, self.closure_sum / self.closure_count
                               / self.poses.shape[2], np.inf)
            closure = np.where(measured.any(axis=0),
                               np.sqrt(mean_sq.min(axis=0, initial=np.inf)) / self.length, 0.0)
            scale = math.sqrt(STANDARD_GRAVITY ** 3 / self.length)
            jerk = np.where(self.jerk_count > 0,
                            np.sqrt(self.jerk_sum / self.jerk_count) / scale, 0.0)
            tilt_mean = np.where(self.count > 0, self.tilt_sum / self.count, 0.0)
        return {"tilt": tilt_mean, "worst_tilt": self.tilt_max.copy(),
                "closure": closure, "jerk": jerk}


def fitness(distance, energy, energy_weight: float):
    """Eq. 14: distance walked minus w_e times the energy spent."""
    return distance - energy_weight * energy


def styled_fitness(distance, energy, measures: dict, energy_weight: float, style: StyleParams,
                   seconds: float, body_length: float):
    """Eq. 14 with the style terms (docs/equations.md, "Style terms"):

        σ = D_v f − w_e E  (D_v ≥ 0),  D_v / f − w_e E  (D_v < 0),
        f = exp(−(w_u θ̄ + w_r R + w_s J)),

    D_v = v T − |D − v T| with a target speed v (m/s), else D; T the trial's seconds, θ̄ the mean
    |tilt|, R the closure error, J the rms jerk (`measures`, zero where the rollout left the
    physics). A factor, not a sum: a gait that walks forward keeps a score above 0, so above
    every trial that left the physics (0), however poor its style. With every term off this is
    eq. 14 (fitness), bit for bit."""
    score = distance
    if style.target_speed:
        goal = style.target_m_s(body_length) * seconds
        score = goal - np.abs(distance - goal)
    terms = [(weight, measures[name]) for weight, name in (
        (style.upright_weight, "tilt"), (style.regularity_weight, "closure"),
        (style.smoothness_weight, "jerk")) if weight]
    if terms:
        # At most e^50 either way: a score stays finite whatever the weights and measures.
        factor = np.exp(-np.minimum(sum(weight * measure for weight, measure in terms),
                                    MAX_EXPONENT))
        score = np.where(score >= 0, score * factor, score / factor)
    return fitness(score, energy, energy_weight)


# --- what a generation did, and why nothing scored -------------------------------------------

def summarize(fitness, measures: dict, seconds: float, body_length: float) -> dict:
    """The record of one generation (docs/formats.md, The --json events): the shares of the
    population that fell ("fell", None without a fall rule), left the physics ("unphysical")
    and went backwards ("backwards", of those that stayed physical), the champion's measures
    ("champion"), and when no one scored above 0 what it was and what helps ("diagnosis")."""
    n = len(fitness)
    champion = int(elite_indices(fitness, 1)[0])
    unphysical = measures["unphysical"]
    fell = measures.get("fell")
    speed = float(measures["travel"][champion]) / seconds
    record = {
        "fell": None if fell is None else float((fell & ~unphysical).sum()) / n,
        "unphysical": float(unphysical.sum()) / n,
        "backwards": float((~unphysical & (measures["travel"] < 0)).sum()) / n,
        "champion": {"speed": speed, "body_speed": speed / body_length,
                     "tilt": math.degrees(float(measures["tilt"][champion])),
                     "worst_tilt": math.degrees(float(measures["worst_tilt"][champion])),
                     "closure": float(measures["closure"][champion]),
                     "jerk": float(measures["jerk"][champion])},
    }
    record["diagnosis"] = diagnosis(fitness, measures) if float(np.max(fitness)) <= 0 else None
    return _finite(record)


HINTS = {
    "unphysical": ("broke the physics limits (a line stretched past twice its drawn length, or "
                   "the body moved faster than 10 m/s)",
                   "stiffer lines (rigidity nearer 1), fewer or weaker muscles, or lines that "
                   "brace the body"),
    "fell": ("fell (the body turned past the fall angle, or its upper half rested on the ground)",
             "a lower body (shorter legs, a wider stance), or a larger fall angle"),
    "backwards": ("went backwards",
                  "drawing the creature facing +x (forward), more generations or a larger "
                  "population"),
    "still": ("barely moved, or spent more energy than it walked",
              "more or stronger muscles, a lower energy weight, or longer trials"),
}


def diagnosis(fitness, measures: dict) -> str:
    """Why every individual scored 0 or less: the commonest of the causes in HINTS (each
    individual counted once, in that order) and what usually helps."""
    unphysical = measures["unphysical"]
    fell = measures.get("fell")
    fell = np.zeros_like(unphysical) if fell is None else fell & ~unphysical
    backwards = ~unphysical & ~fell & (measures["travel"] < 0)
    still = ~unphysical & ~fell & ~backwards
    counts = {"unphysical": unphysical.sum(), "fell": fell.sum(), "backwards": backwards.sum(),
              "still": still.sum()}
    n = len(fitness)
    cause = max(counts, key=lambda k: counts[k])
    shares = ", ".join(f"{100 * c / n:.0f}% {HINTS[k][0].split(' (')[0]}"
                       for k, c in counts.items() if c)
    what, helps = HINTS[cause]
    return (f"no individual scored above 0 ({shares}); most {what}. "
            f"What usually helps: {helps}.")


def _finite(value):
    """The record with every non-finite number as None (JSON has none)."""
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value

"""Open-loop sine drives: the floor a gait search must clear (issue 17).

A sine drive has no network and reads no sensor: it swings muscle m's target length about its
drawn length L_m as L_m (1 + a_m sin(2π f t + φ_m)), one frequency f per drive, an amplitude a_m
(a share of L_m) and a phase φ_m per muscle. It drives the muscles as a network does, by outputs
in [-1, 1] that move the targets by at most ControlParams.max_delta L_m per control step (see
simulate.rollout), so a fast or wide swing is followed as fast as a network could. A random
search of such drives, given the same simulated seconds as evolution, is the simplest gait
search there is; a search that does worse than it is not finding what the body can do.
"""

from __future__ import annotations

import numpy as np

from .simulate import ControlParams, PhysicsParams, rollout, trial_score
from .terrain import flat_terrain

MIN_HZ, MAX_HZ = 0.25, 3.0
"""Range of the drives' frequencies: strides of 4 s down to 1/3 s, the fastest the network's
clock (eq. 13, controller.CLOCK_SCALE) can beat."""


class SineDrive:
    """N open-loop drives of M muscles, with the controller's `forward(inputs, t)`. It keeps the
    targets it has set (as shares of the drawn lengths, the way rollout moves and clamps them),
    so one drive serves one rollout."""

    def __init__(self, amplitude, frequency_hz, phase, control: ControlParams = ControlParams()):
        self.amplitude = np.asarray(amplitude, dtype=np.float64)       # (N, M), share of L
        self.omega = 2 * np.pi * np.asarray(frequency_hz, dtype=np.float64)[:, None]   # (N, 1)
        self.phase = np.asarray(phase, dtype=np.float64)               # (N, M) radians
        self.control = control
        self.offset = np.zeros_like(self.amplitude)
        """(N, M): target length / drawn length - 1, as rollout holds it."""

    def forward(self, inputs, time_s: float) -> np.ndarray:
        """(N, M) outputs at simulated time `time_s`; the inputs are not read."""
        c = self.control
        wanted = self.amplitude * np.sin(self.omega * time_s + self.phase)
        out = np.clip((wanted - self.offset) / c.max_delta, -1.0, 1.0)
        self.offset = np.clip(self.offset + out * c.max_delta, c.min_ratio - 1, c.max_ratio - 1)
        return out


def random_drives(rng: np.random.Generator, n: int, n_muscles: int,
                  control: ControlParams = ControlParams()) -> SineDrive:
    """N drives with every amplitude (up to the muscles' range), frequency and phase uniform."""
    reach = min(1 - control.min_ratio, control.max_ratio - 1)
    return SineDrive(rng.uniform(0.0, reach, (n, n_muscles)), rng.uniform(MIN_HZ, MAX_HZ, n),
                     rng.uniform(0.0, 2 * np.pi, (n, n_muscles)), control)


def sine_baseline(model, n: int = 200, seconds: float = 20.0, seed: int = 0,
                  physics: PhysicsParams = PhysicsParams(),
                  control: ControlParams = ControlParams(),
                  fall_angle: float | None = None, terrain=None) -> np.ndarray:
    """(n,) metres: the distance each of `n` random sine drives (from `seed`) makes in `seconds`
    on `terrain` (default flat), scored as evolution scores a trial (trial_score: a fall credits
    the share of the trial before it, a rollout beyond the physics' limits 0). The baseline of
    issue 17 is the best of them, in body lengths."""
    drives = random_drives(np.random.default_rng(seed), n, model.n_muscles, control)
    ground = terrain if terrain is not None else flat_terrain(model)
    result = rollout(model, drives, [ground] * n, seconds, physics, control,
                     fall_angle=fall_angle, end_at_fall=True)
    distance, _ = trial_score(model, result, seconds)
    return distance


SINE_DRIVES = 200
"""Drives the floor tries by default (bench --gait --sine N)."""


def sine_floor(model, settings, n: int = SINE_DRIVES, seed: int = 0) -> dict:
    """The floor of issue 17 for `model` under evolution `settings` (its trial seconds, physics,
    control and fall rule): the best of `n` random sine drives on flat ground, in metres and
    body lengths."""
    distance = sine_baseline(model, n, settings.seconds, seed, settings.physics,
                             settings.control, settings.fall_angle)
    best = float(distance.max())
    return {"drives": n, "distance": best, "body_lengths": best / model.body_length}

"""The settings of an evolution (paper §5.2): EvolveSettings, their defaults and limits, and
SettingsError. A run's settings are parsed and checked once, by EvolveSettings.from_dict (from a
checkpoint or genome file) or by the evolve command's options (cmd_evolve)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from . import ga
from .controller import DEFAULT_HIDDEN
from .params import finite_number, whole_number
from .physics import PhysicsParams
from .simulate import ControlParams
from .style import StyleParams
from .terrain import TerrainParams

BACKENDS = ("auto", "numpy", "numba")
"""The backends a run may name (see backend.py, which runs them)."""
MAX_HIDDEN = 4096
"""Most hidden neurons a network may have."""
DEFAULT_ENERGY_WEIGHT = 0.001
"""w_e of eq. 14, metres per unit of Σ|Δ output|. The paper leaves it to the user; random networks
on the biped spend 0.2-54 units before they fall or the 30 s end (the default fall rule), so this
costs a wasteful one at most ~0.05 m: a tie-breaker between gaits, never a rival to distance."""


DEFAULT_FALL_ANGLE = 60.0
"""Eq. 14 rewards distance however it is made: without a fall rule the biped learned to fall and
crawl, and the quadruped and crawler to roll over and squirm on their backs. Counting the whole
distance up to a fall, the biped learned to dash 3 m and fall after 4-7 s, hence the share. With
the tilt test alone the biped's champions sat on their tails and shuffled, hence the body test."""
MUSCLE_MAX_DELTA = 0.1
"""The control setting evolution uses by default: a muscle may change by up to 10% of its drawn
length per control step. At 5% the biped's best gait plateaued near 6 m in 30 s whatever the
generations (4 body lengths); at 10% it walks 7-16 m after 40 generations."""


DEFAULT_GENERATIONS = 300
"""With the compiled kernel 300 generations of 50 take less time than the paper-scale 100 did on
numpy (issue 17's budget); the biped gains little past 100, the quadruped does (docs/benchmarks.md)."""
DEFAULT_MUTATION = 0.35
"""mu_mut by default: 3.5 times the paper's (ga.MU_MUT, the Paper preset). 0.2 already walked
the quadruped farther than 0.1 (11-20 body lengths against 6-13 over 100-200 generations); at
300 generations 0.35 left fewer runs stuck on a poor gait than 0.2 (seeds 4-6, 4-10 for the
crawler and the strider: the quadruped's worst 18.0 against 7.0, the strider reaching 5 body
lengths in 5 runs of 7 against 3, the crawler in 6 of 7 against 4, though its best runs walked
less far), the others as far, at no more CPU (docs/benchmarks.md); 0.05 and 0.02 did worse."""
FINAL_TRIALS = 8
"""Fresh terrains on which each of the last generation's FINAL_CANDIDATES fittest walks again
before the run hands over its champion (0: the fittest, as the paper). A generation's fittest is
the luckiest on its one terrain as much as the best: judged on 5 terrains it never saw, the
quadruped's champion of 100 generations walked 6.3-9.4 body lengths in seeds 1-3, and the one
re-evaluation picked from the ten fittest 8.7-12.1 (docs/benchmarks.md)."""
FINAL_CANDIDATES = 10
MAX_FINAL_TRIALS = 1000

MAX_SECONDS = 3600.0
"""Longest trial (simulated seconds) evolve runs, and simulate records."""
MAX_ENERGY_WEIGHT = 1000.0
"""Past this w_e the energy term alone decides (a gait's energy is at least about 1) and a
fitness could overflow."""


NESTED = {"terrain": TerrainParams, "physics": PhysicsParams, "control": ControlParams,
          "style": StyleParams}
"""The groups of settings, each a Params of its own."""


class SettingsError(ValueError):
    """Settings that cannot run; str() names the setting."""


@dataclass
class EvolveSettings:
    population: int = 50
    generations: int = DEFAULT_GENERATIONS
    seconds: float = 30.0
    seed: int = 0
    hidden: int = DEFAULT_HIDDEN
    energy_weight: float = DEFAULT_ENERGY_WEIGHT
    fall_angle: float = DEFAULT_FALL_ANGLE
    """degrees: a creature whose body turns further than this from its drawn pose, or whose
    upper half rests on the ground (for simulate.FALL_REST_S), has fallen; its trial counts the
    energy up to then and the distance made by then times the share of the trial it stayed up
    (0: no fall rule)."""
    mu_cross: float = ga.MU_CROSS
    mu_mut: float = DEFAULT_MUTATION
    elites: int = ga.ELITES
    final_trials: int = FINAL_TRIALS
    """terrains each of the last generation's FINAL_CANDIDATES fittest walks again; the one of
    best mean fitness there becomes the run's champion (0: the fittest of the last generation,
    as the paper)."""
    target_fitness: float | None = None
    workers: int | None = None
    """worker processes; None = every core. Never changes the result."""
    backend: str = "auto"
    """what simulates (backend.BACKENDS): numpy, numba, or auto (numba where it runs). The
    evolve command records the one that ran; the backends agree bit for bit where the compiled
    controller reaches numpy's tanh (see kernel_numba), so a resume may change it, with a warning
    (cmd_evolve)."""
    terrain: TerrainParams = field(default_factory=TerrainParams)
    physics: PhysicsParams = field(default_factory=PhysicsParams)
    control: ControlParams = field(
        default_factory=lambda: ControlParams(max_delta=MUSCLE_MAX_DELTA))
    style: StyleParams = field(default_factory=StyleParams)
    """the style terms of the fitness (style.py); all off by default: eq. 14."""
    pairs: bool = True
    """drive the model's pairs of limbs by a symmetric controller (controller.Network); False:
    every muscle has genes of its own."""

    # Settings a resumed run may change: they do not alter what any generation computes.
    RESUMABLE = ("generations", "target_fitness", "workers", "backend")

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        for k in NESTED:
            d[k] = d[k].to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "EvolveSettings":
        if not isinstance(d, dict):
            raise SettingsError("settings must be an object")
        nested = NESTED
        values = {}
        for f in fields(cls):
            if f.name not in d:
                continue
            v = d[f.name]
            try:
                values[f.name] = nested[f.name].from_dict(v) if f.name in nested else v
            except (TypeError, ValueError, AttributeError) as e:
                raise SettingsError(f"settings.{f.name}: {e}") from None
        # Settings recorded before the final re-evaluation existed handed over the fittest.
        values.setdefault("final_trials", 0)
        settings = cls(**values)
        try:
            settings.check()
        except SettingsError as e:
            raise SettingsError(f"settings: {e}") from None
        return settings

    def check(self) -> None:
        def need(ok, message):
            if not ok:
                raise SettingsError(message)

        def whole(name, low, high=None):
            v = getattr(self, name)
            need(whole_number(v) and v >= low
                 and (high is None or v <= high),
                 f"{name} must be a whole number >= {low}" + (f" and <= {high}" if high else "")
                 + f", not {v!r}")

        def number(name, low, high=math.inf):
            v = getattr(self, name)
            need(finite_number(v)
                 and low <= v <= high, f"{name} must be a number from {low:g} to {high:g}, "
                                       f"not {v!r}")

        whole("population", 1, 100_000)
        whole("generations", 0)
        whole("seed", 0)
        whole("hidden", 1, MAX_HIDDEN)
        whole("elites", 0)
        whole("final_trials", 0, MAX_FINAL_TRIALS)
        need(self.elites <= self.population,
             f"elites ({self.elites}) cannot exceed the population ({self.population})")
        number("seconds", self.physics.dt, MAX_SECONDS)      # at least one step
        number("energy_weight", 0.0, MAX_ENERGY_WEIGHT)
        number("fall_angle", 0.0, 180.0)
        number("mu_cross", 0.0, 1.0)
        number("mu_mut", 0.0, 1.0)
        if self.target_fitness is not None:
            number("target_fitness", -math.inf)
        if self.workers is not None:
            whole("workers", 1, 1024)
        need(isinstance(self.pairs, bool), f"pairs must be true or false, not {self.pairs!r}")
        need(self.backend in BACKENDS,
             f"backend must be one of {', '.join(BACKENDS)}, not {self.backend!r}")
        for params in (self.terrain, self.physics, self.control, self.style):
            try:
                params.check()
            except (TypeError, ValueError) as e:
                raise SettingsError(str(e)) from None

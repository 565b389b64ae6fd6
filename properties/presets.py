"""The evolution settings of a creature (Object.creeper) as the engine's `evolve` flags, and the
presets that set them."""

import math

import numpy as np

from ..creeper_addon.cmd_evolve import settings_from_flags
from ..creeper_addon import ga
from ..creeper_addon.settings import EvolveSettings

# Settings passed to `evolve` as flags, in panel order: property name -> command-line flag.
SETTINGS_FLAGS = {
    "population": "--population", "generations": "--generations", "seconds": "--seconds",
    "energy_weight": "--energy-weight", "fall_angle": "--fall-angle",
    "bump_height": "--bump-height",
    "bump_length": "--bump-length", "roughness": "--roughness", "slope": "--slope",
    "gravity": "--gravity", "drag": "--drag", "self_collision": "--self-collision",
    "friction": "--friction", "backend": "--backend",
    "mutation": "--mutation", "crossover": "--crossover", "elites": "--elites",
    "final_trials": "--final-trials", "hidden": "--hidden", "pairs": "--pairs", "seed": "--seed",
    "workers": "--workers",
    "target_speed": "--target-speed", "speed_unit": "--speed-unit",
    "upright_weight": "--upright-weight", "regularity_weight": "--regularity-weight",
    "smoothness_weight": "--smoothness-weight",
}

# The same settings as EvolveSettings fields: property name -> (group of settings or None, field).
SETTINGS_FIELDS = {
    "population": (None, "population"), "generations": (None, "generations"),
    "seconds": (None, "seconds"), "energy_weight": (None, "energy_weight"),
    "fall_angle": (None, "fall_angle"), "bump_height": ("terrain", "bump_height"),
    "bump_length": ("terrain", "bump_length"), "roughness": ("terrain", "roughness"),
    "slope": ("terrain", "slope"), "gravity": ("physics", "gravity"),
    "drag": ("physics", "drag"), "self_collision": ("physics", "self_collision"),
    "friction": ("physics", "friction"),
    "mutation": (None, "mu_mut"), "crossover": (None, "mu_cross"), "elites": (None, "elites"),
    "final_trials": (None, "final_trials"), "hidden": (None, "hidden"), "pairs": (None, "pairs"),
    "seed": (None, "seed"),
    "target_speed": ("style", "target_speed"), "upright_weight": ("style", "upright_weight"),
    "regularity_weight": ("style", "regularity_weight"),
    "smoothness_weight": ("style", "smoothness_weight"),
}

STYLE_OFF = {"target_speed": 0.0, "upright_weight": 0.0, "regularity_weight": 0.0,
             "smoothness_weight": 0.0}

# The style presets are starting points (see docs/equations.md, Style terms): evolved champions
# of the biped and a tripod have a mean tilt of 0.15-0.35 rad, a closure error of 0.05-0.15 body
# lengths and a jerk of 1.7-3, so Walk's weights (2, 2, 0.1) keep about 0.5-0.8 of a champion's
# distance for each term, and an upright, regular, smooth gait gains on it.
PRESETS = {
    'PAPER': ("Paper", "The paper's settings: eq. 14 (distance less energy), its 16-bit GA and "
                       "rates, 50 individuals, 30 s per trial; no style terms",
              {**STYLE_OFF, "population": 50, "generations": 100, "seconds": 30.0,
               "mutation": ga.MU_MUT, "crossover": ga.MU_CROSS, "elites": ga.ELITES,
               "final_trials": 0, "pairs": False}),
    'WALK': ("Walk", "A walk: half a body length per second, kept upright and regular",
             {"target_speed": 0.5, "speed_unit": 'BODIES', "upright_weight": 2.0,
              "regularity_weight": 2.0, "smoothness_weight": 0.1}),
    'RUN': ("Run", "A run: as fast as 1.5 body lengths per second, only a light upright term",
            {"target_speed": 1.5, "speed_unit": 'BODIES', "upright_weight": 1.0}),
    'CAREFUL': ("Careful", "Slow, upright and regular: a quarter body length per second, "
                           "strong upright, regularity and smoothness terms",
                {"target_speed": 0.25, "speed_unit": 'BODIES', "upright_weight": 4.0,
                 "regularity_weight": 4.0, "smoothness_weight": 0.2}),
    'QUICK': ("Quick Look", "A small, short run to see whether a design can move at all",
              {"population": 20, "generations": 20, "seconds": 10.0}),
    'LONG': ("Long Run", "A large population over many generations, for a final gait",
             {"population": 100, "generations": 300}),
}


# Module functions, not methods: bpy 4.2 as a Python module crashes at interpreter exit when a
# registered PropertyGroup class carries Python methods.
def panel_value(settings, name: str):
    """A property of the panel as the engine takes it: Friction is infinite while Infinite
    Friction is on (a float property cannot be typed infinite)."""
    if name == "friction" and settings.friction_infinite:
        return math.inf
    return getattr(settings, name)


def settings_flags(settings, resume=False) -> list[str]:
    """The settings as `evolve` command-line flags. A resumed run keeps the settings it was made
    with, except those that do not change what a generation computes."""
    out = []
    for name, flag in SETTINGS_FLAGS.items():
        value = panel_value(settings, name)
        if (resume and name not in EvolveSettings.RESUMABLE) or (name == "workers" and value == 0):
            continue
        if isinstance(value, bool):
            out.append(flag if value else flag.replace("--", "--no-", 1))
        elif isinstance(value, str):
            out += [flag, value.lower()]     # an enum: its identifiers are the engine's words
        else:
            # A float property holds 32 bits: pass the shortest decimal it reads back as, the
            # number shown and typed (0.1), not the float32's exact value (0.10000000149011612).
            out += [flag, str(np.float32(value)) if isinstance(value, float) else
                    value if isinstance(value, str) else repr(value)]
    return out


def _field(settings: EvolveSettings, name: str):
    group, field = SETTINGS_FIELDS[name]
    return getattr(getattr(settings, group) if group else settings, field)


def apply_settings(panel, settings: EvolveSettings) -> list[str]:
    """Set the panel (an Object.creeper) to a run's settings, its workers kept, so that Evolve
    would repeat the run. Returns the labels of the settings the panel cannot hold as the run
    had them (beyond a property's range, say), which it shows otherwise."""
    panel.friction_infinite = math.isinf(settings.physics.friction)
    for name in SETTINGS_FIELDS:
        if not (name == "friction" and panel.friction_infinite):
            setattr(panel, name, _field(settings, name))
    panel.speed_unit = settings.style.speed_unit.upper()
    shown = settings_from_flags(settings_flags(panel))
    return [panel.bl_rna.properties[name].name for name in SETTINGS_FIELDS
            if _field(shown, name) != _field(settings, name)]


def apply_preset(settings, key: str) -> None:
    """Set every setting from preset `key` (its values, else the defaults), but the seed, the
    workers and the backend."""
    values = PRESETS[key][2]
    for name in (*SETTINGS_FLAGS, "friction_infinite"):
        if name in ("seed", "workers", "backend"):
            continue
        default = settings.bl_rna.properties[name].default
        setattr(settings, name, values.get(name, default))

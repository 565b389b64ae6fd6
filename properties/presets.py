"""The evolution settings of a creature (Object.creeper) as the engine's `evolve` flags, and the
presets that set them."""

import numpy as np

from ..creeper_addon.cmd_evolve import settings_from_flags
from ..creeper_addon.settings import EvolveSettings

# Settings passed to `evolve` as flags, in panel order: property name -> command-line flag.
SETTINGS_FLAGS = {
    "population": "--population", "generations": "--generations", "seconds": "--seconds",
    "energy_weight": "--energy-weight", "fall_angle": "--fall-angle",
    "bump_height": "--bump-height",
    "bump_length": "--bump-length", "roughness": "--roughness", "slope": "--slope",
    "gravity": "--gravity", "drag": "--drag", "self_collision": "--self-collision",
    "mutation": "--mutation", "crossover": "--crossover", "elites": "--elites",
    "hidden": "--hidden", "seed": "--seed", "workers": "--workers",
}

# The same settings as EvolveSettings fields: property name -> (group of settings or None, field).
SETTINGS_FIELDS = {
    "population": (None, "population"), "generations": (None, "generations"),
    "seconds": (None, "seconds"), "energy_weight": (None, "energy_weight"),
    "fall_angle": (None, "fall_angle"), "bump_height": ("terrain", "bump_height"),
    "bump_length": ("terrain", "bump_length"), "roughness": ("terrain", "roughness"),
    "slope": ("terrain", "slope"), "gravity": ("physics", "gravity"),
    "drag": ("physics", "drag"), "self_collision": ("physics", "self_collision"),
    "mutation": (None, "mu_mut"), "crossover": (None, "mu_cross"), "elites": (None, "elites"),
    "hidden": (None, "hidden"), "seed": (None, "seed"),
}

PRESETS = {
    'PAPER': ("Paper", "The paper's settings: 50 individuals, 30 s per trial", {}),
    'QUICK': ("Quick Look", "A small, short run to see whether a design can move at all",
              {"population": 20, "generations": 20, "seconds": 10.0}),
    'LONG': ("Long Run", "A large population over many generations, for a final gait",
             {"population": 100, "generations": 300}),
}


# Module functions, not methods: bpy 4.2 as a Python module crashes at interpreter exit when a
# registered PropertyGroup class carries Python methods.
def settings_flags(settings, resume=False) -> list[str]:
    """The settings as `evolve` command-line flags. A resumed run keeps the settings it was made
    with, except those that do not change what a generation computes."""
    out = []
    for name, flag in SETTINGS_FLAGS.items():
        value = getattr(settings, name)
        if (resume and name not in EvolveSettings.RESUMABLE) or (name == "workers" and value == 0):
            continue
        if isinstance(value, bool):
            out.append(flag if value else flag.replace("--", "--no-", 1))
        else:
            # A float property holds 32 bits: pass the shortest decimal it reads back as, the
            # number shown and typed (0.1), not the float32's exact value (0.10000000149011612).
            out += [flag, str(np.float32(value)) if isinstance(value, float) else repr(value)]
    return out


def _field(settings: EvolveSettings, name: str):
    group, field = SETTINGS_FIELDS[name]
    return getattr(getattr(settings, group) if group else settings, field)


def apply_settings(panel, settings: EvolveSettings) -> list[str]:
    """Set the panel (an Object.creeper) to a run's settings, its workers kept, so that Evolve
    would repeat the run. Returns the labels of the settings the panel cannot hold as the run
    had them (beyond a property's range, say), which it shows otherwise."""
    for name in SETTINGS_FIELDS:
        setattr(panel, name, _field(settings, name))
    shown = settings_from_flags(settings_flags(panel))
    return [panel.bl_rna.properties[name].name for name in SETTINGS_FIELDS
            if _field(shown, name) != _field(settings, name)]


def apply_preset(settings, key: str) -> None:
    """Set every setting from preset `key` (its values, else the defaults), but the seed and
    workers."""
    values = PRESETS[key][2]
    for name in SETTINGS_FLAGS:
        if name in ("seed", "workers"):
            continue
        default = settings.bl_rna.properties[name].default
        setattr(settings, name, values.get(name, default))

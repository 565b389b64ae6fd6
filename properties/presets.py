"""The evolution settings of a creature (Object.creeper) as the engine's `evolve` flags, and the
presets that set them."""

import numpy as np

from ..creeper_addon.settings import EvolveSettings

# Settings passed to `evolve` as flags, in panel order: property name -> command-line flag.
SETTINGS_FLAGS = {
    "population": "--population", "generations": "--generations", "seconds": "--seconds",
    "energy_weight": "--energy-weight", "fall_angle": "--fall-angle",
    "bump_height": "--bump-height",
    "bump_length": "--bump-length", "roughness": "--roughness", "slope": "--slope",
    "gravity": "--gravity", "drag": "--drag", "self_collision": "--self-collision",
    "backend": "--backend",
    "mutation": "--mutation", "crossover": "--crossover", "elites": "--elites",
    "hidden": "--hidden", "seed": "--seed", "workers": "--workers",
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
            out += [flag, str(np.float32(value)) if isinstance(value, float) else
                    value if isinstance(value, str) else repr(value)]
    return out


def apply_preset(settings, key: str) -> None:
    """Set every setting from preset `key` (its values, else the defaults), but the seed, the
    workers and the backend."""
    values = PRESETS[key][2]
    for name in SETTINGS_FLAGS:
        if name in ("seed", "workers", "backend"):
            continue
        default = settings.bl_rna.properties[name].default
        setattr(settings, name, values.get(name, default))

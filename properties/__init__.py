"""What the add-on saves in a .blend and in Blender's preferences: each creature's evolution
settings and run state (Object.creeper), its bake settings (Object.creeper_bake), the add-on's
preferences; and the mapping of those settings to the engine's (presets). MODULES lists every
module that registers something, in registration order."""

from . import bake, creature, preferences

MODULES = (preferences, creature, bake)

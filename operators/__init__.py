"""Blender operators: thin converters between scene data and the engine. MODULES lists every
module that registers something, in registration order."""

from . import bake, creatures, evolve, model_ops, preview

MODULES = (model_ops, creatures, evolve, bake, preview)

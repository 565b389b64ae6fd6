"""Blender operators: thin converters between scene data and the engine. MODULES lists every
module that registers something, in registration order."""

from . import bake, creatures, evolve, evolve_runs, model_ops, preview

MODULES = (model_ops, creatures, evolve_runs, evolve, bake, preview)

"""Blender operators: thin converters between scene data and the engine. MODULES lists every
module that registers something, in registration order."""

from . import bake, creatures, evolve, evolve_runs, load_run, model_ops, pairs, preview

MODULES = (model_ops, pairs, creatures, evolve_runs, evolve, load_run, bake, preview)

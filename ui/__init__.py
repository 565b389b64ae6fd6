"""Sidebar panels, menus, per-object properties and the fitness graph. MODULES lists every module
that registers something, in registration order (preferences and properties first: the rest use
them)."""

from . import bake, menus, panels, preferences, properties

MODULES = (preferences, properties, panels, menus, bake)

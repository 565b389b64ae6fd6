"""Sidebar panels, menus, per-object properties and the fitness graph. MODULES lists every module
that registers something, in registration order (properties first: the rest use them)."""

from . import bake, menus, panels, properties

MODULES = (properties, panels, menus, bake)

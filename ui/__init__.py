"""Sidebar panels and menus. MODULES lists every module that registers something, in
registration order."""

from . import bake, menus, panels

MODULES = (panels, menus, bake)

"""Creeper for Blender: draw a stick-figure creature as a mesh, evolve a neural gait for it in a
background process, bake the result as an animation (docs/formats.md). This file only wires the
Blender modules of properties/, operators/ and ui/ together; the engine lives in creeper_addon/ and
never imports bpy."""

import bpy

from . import operators, properties, ui

_MODULES = (*properties.MODULES, *operators.MODULES, *ui.MODULES)


def register():
    for module in _MODULES:
        for cls in module.CLASSES:
            bpy.utils.register_class(cls)
    # Properties, menu entries and handlers attach to Blender's own types, so they go on after
    # every class of ours exists and come off before any of ours goes.
    for module in _MODULES:
        if hasattr(module, "register_properties"):
            module.register_properties()


def unregister():
    for module in reversed(_MODULES):
        if hasattr(module, "unregister_properties"):
            module.unregister_properties()
    for module in reversed(_MODULES):
        for cls in reversed(module.CLASSES):
            bpy.utils.unregister_class(cls)

"""Creatures in and out: the bundled ones (Add > Creeper), import and export of the model text
format (docs/formats.md, "The model text format"). Round trip exact through the engine's
parse_model / format_model."""

import os

import bpy
from bpy_extras.io_utils import ExportHelper, ImportHelper

from ..creeper_addon import model as engine_model
from ..creeper_addon.bundled import MODELS_DIR, bundled_model_paths
from . import mesh_model
from .checks import creature_poll, value_or_report
from .muscle_view import ensure_muscle_view

EXTENSION = ".txt"


def bundled_models() -> list[tuple[str, str]]:
    """(stem, path) of every bundled creature, read from the folder each time it is asked."""
    return [(os.path.basename(p)[:-len(EXTENSION)], p) for p in bundled_model_paths()]


def add_creature(context, model, location=(0.0, 0.0, 0.0)) -> bpy.types.Object:
    """A new mesh object for `model` in the active collection, selected and active."""
    if context.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    mesh = mesh_model.mesh_from_model(model, model.name)
    obj = bpy.data.objects.new(model.name, mesh)
    obj.location = location
    obj.creeper.model_name = model.name
    context.collection.objects.link(obj)
    for other in context.selected_objects:
        other.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj
    context.view_layer.update()
    ensure_muscle_view(obj)
    return obj


def _read_or_report(operator, path):
    return value_or_report(operator, engine_model.ModelError, engine_model.read_model, path)


# Blender keeps only the strings of a dynamic enum that Python keeps alive.
_model_items = []


def _bundled_items(self, context):
    _model_items[:] = [(stem, bpy.path.display_name(stem), f"Add the bundled creature {stem}")
                       for stem, _ in bundled_models()]
    return _model_items


class CREEPER_OT_add_model(bpy.types.Operator):
    """Add a bundled Creeper creature at the 3D cursor, its muscles marked"""
    bl_idname = "creeper.add_model"
    bl_label = "Add Creeper Creature"
    bl_options = {'REGISTER', 'UNDO'}

    model: bpy.props.EnumProperty(name="Creature", items=_bundled_items,
                                  description="Which bundled creature to add")

    def execute(self, context):
        paths = dict(bundled_models())
        if self.model not in paths:
            self.report({'ERROR'}, f"No bundled creature {self.model!r} in {MODELS_DIR}")
            return {'CANCELLED'}
        model = _read_or_report(self, paths[self.model])
        if model is None:
            return {'CANCELLED'}
        obj = add_creature(context, model, context.scene.cursor.location)
        self.report({'INFO'}, f"Added {mesh_model.mesh_terms(model.summary())}")
        return {'FINISHED'}


class CREEPER_OT_import_model(bpy.types.Operator, ImportHelper):
    """Import a creature from a Creeper model text file"""
    bl_idname = "import_scene.creeper_model"
    bl_label = "Import Creeper Model"
    bl_options = {'REGISTER', 'UNDO'}

    filename_ext = EXTENSION
    filter_glob: bpy.props.StringProperty(default="*" + EXTENSION, options={'HIDDEN'})

    def execute(self, context):
        model = _read_or_report(self, self.filepath)
        if model is None:
            return {'CANCELLED'}
        obj = add_creature(context, model)
        self.report({'INFO'}, f"Imported {mesh_model.mesh_terms(model.summary())}")
        return {'FINISHED'}


class CREEPER_OT_export_model(bpy.types.Operator, ExportHelper):
    """Export the active creature as a Creeper model text file"""
    bl_idname = "export_scene.creeper_model"
    bl_label = "Export Creeper Model"

    filename_ext = EXTENSION
    filter_glob: bpy.props.StringProperty(default="*" + EXTENSION, options={'HIDDEN'})

    @classmethod
    def poll(cls, context):
        return creature_poll(cls, context, local=False)     # exporting reads it only

    def execute(self, context):
        model = mesh_model.model_or_report(self, context.active_object)
        if model is None:
            return {'CANCELLED'}
        try:
            engine_model.write_model(model, self.filepath)
        except OSError as e:
            self.report({'ERROR'}, f"{self.filepath}: cannot write: {e.strerror or e}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Exported {model.name} to {self.filepath}")
        return {'FINISHED'}


CLASSES = (CREEPER_OT_add_model, CREEPER_OT_import_model, CREEPER_OT_export_model)

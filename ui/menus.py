"""Menu entries: Add > Creeper, the edit-mode Edge menu, File > Import / Export."""

import bpy

from ..operators.creatures import bundled_models
from ..operators.model_ops import CREEPER_OT_clear_muscle, CREEPER_OT_mark_muscle
from ..operators.pairs import CREEPER_OT_clear_pair, CREEPER_OT_mark_pair


class CREEPER_MT_add(bpy.types.Menu):
    """The bundled creatures, read from the models folder each time the menu opens"""
    bl_idname = "CREEPER_MT_add"
    bl_label = "Creeper"

    def draw(self, context):
        layout = self.layout
        models = bundled_models()
        if not models:
            layout.label(text="No bundled creatures found")
        for stem, _ in models:
            layout.operator("creeper.add_model", text=bpy.path.display_name(stem)).model = stem


def _draw_add(self, context):
    self.layout.menu(CREEPER_MT_add.bl_idname, icon='OUTLINER_OB_ARMATURE')


def _draw_edges(self, context):
    layout = self.layout
    layout.separator()
    layout.operator(CREEPER_OT_mark_muscle.bl_idname)
    layout.operator(CREEPER_OT_clear_muscle.bl_idname)
    layout.operator(CREEPER_OT_mark_pair.bl_idname)
    layout.operator(CREEPER_OT_clear_pair.bl_idname)


def _draw_import(self, context):
    self.layout.operator("import_scene.creeper_model", text="Creeper Model (.txt)")
    self.layout.operator("creeper.load_run", text="Creeper Run (best.json, run folder)")


def _draw_export(self, context):
    self.layout.operator("export_scene.creeper_model", text="Creeper Model (.txt)")


_ENTRIES = (
    ("VIEW3D_MT_add", _draw_add),
    ("VIEW3D_MT_edit_mesh_edges", _draw_edges),
    ("TOPBAR_MT_file_import", _draw_import),
    ("TOPBAR_MT_file_export", _draw_export),
)

CLASSES = (CREEPER_MT_add,)


def register_properties():
    for menu, draw in _ENTRIES:
        getattr(bpy.types, menu).append(draw)


def unregister_properties():
    for menu, draw in reversed(_ENTRIES):
        getattr(bpy.types, menu).remove(draw)

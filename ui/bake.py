"""The Bake panel: the creature's bake settings (properties.bake), Bake and Preview."""

import bpy

from ..operators.checks import active_mesh
from .panels import _Panel


class CREEPER_PT_bake(_Panel, bpy.types.Panel):
    bl_label = "Bake"

    @classmethod
    def poll(cls, context):
        return active_mesh(context) is not None

    def draw(self, context):
        obj = context.active_object
        settings = obj.creeper_bake
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(settings, "length")
        if settings.length == 'SECONDS':
            layout.prop(settings, "seconds")
            layout.prop(settings, "start_frame")
        layout.prop(settings, "ground")
        if settings.ground == 'SEED':
            layout.prop(settings, "terrain_seed")
        elif settings.ground == 'OBJECT':
            layout.prop(settings, "ground_object")
        layout.prop(settings, "camera")
        layout.prop(settings, "light")
        evolved = bool(obj.creeper.best_genome.strip())
        if not evolved:
            layout.label(text="Evolve a gait first", icon='INFO')
        column = layout.column(align=True)
        column.enabled = evolved
        column.operator("creeper.bake", icon='ARMATURE_DATA')
        column.operator("creeper.preview", text="Preview Best", icon='PLAY').network = 'BEST'
        row = layout.row(align=True)
        row.operator("creeper.preview", text="Preview Random Network",
                     icon='PLAY').network = 'RANDOM'


CLASSES = (CREEPER_PT_bake,)

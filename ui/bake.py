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
        if obj.creeper.best_ever_genome:
            layout.prop(settings, "gait")
        layout.prop(settings, "mode")
        if settings.mode == 'CYCLE':
            layout.prop(settings, "strides")
            layout.prop(settings, "in_place")
        else:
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
        if settings.cycle_frames and settings.baked_for == obj.name:
            draw_cycle(layout.box(), settings)


def draw_cycle(layout, settings):
    """The figures of the walk cycle last baked."""
    column = layout.column(align=True)
    column.label(text=f"Walk cycle: {settings.cycle_frames} frames, "
                      f"{settings.cycle_strides} stride{'s' if settings.cycle_strides > 1 else ''}",
                 icon='FILE_REFRESH')
    column.label(text=f"Period {settings.cycle_period_s:.3f} s "
                      f"({settings.cycle_period_frames:.2f} frames)")
    column.label(text=f"Stride {settings.cycle_stride_m:.3f} m, "
                      f"speed {settings.cycle_speed_m_s:.3f} m/s")
    column.label(text=f"Closure error {settings.cycle_closure_pct:.2f}% of body length")
    if settings.cycle_confirmed_by:
        column.label(text=f"Period confirmed by the {settings.cycle_confirmed_by}",
                     icon='CHECKMARK')
    else:
        column.label(text="Period unconfirmed: the gait barely repeats", icon='ERROR')


CLASSES = (CREEPER_PT_bake,)

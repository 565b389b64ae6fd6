"""Editing a creature: check it, mark and clear muscles."""

import bpy
import numpy as np

from . import mesh_model
from .checks import active_mesh, report_warnings
from .muscle_view import ensure_muscle_view


class CREEPER_OT_check_model(bpy.types.Operator):
    """Check that the active mesh is a creature the engine can simulate; select what is wrong"""
    bl_idname = "creeper.check_model"
    bl_label = "Check Creature"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        if active_mesh(context) is None:
            cls.poll_message_set("Select the creature's mesh")
            return False
        return True

    def execute(self, context):
        obj = context.active_object
        try:
            model, warnings = mesh_model.model_from_object(obj)
        except mesh_model.MeshModelError as e:
            if e.vertices or e.edges:
                mesh_model.select_elements(obj, e.vertices, e.edges)
            self.report({'ERROR'}, e.message)
            # The check did its job (the selection shows the problem), so this is an undo step.
            return {'FINISHED'}
        report_warnings(self, warnings)
        self.report({'INFO'}, f"OK, {mesh_model.mesh_terms(model.summary())}")
        return {'FINISHED'}


class _SetMuscle:
    """Shared by Mark and Clear: set creeper_muscle on the selected edges of every mesh in
    edit mode."""
    bl_options = {'REGISTER', 'UNDO'}
    value = None

    @classmethod
    def poll(cls, context):
        return context.mode == 'EDIT_MESH'

    def execute(self, context):
        objects = [o for o in context.objects_in_mode_unique_data if o.type == 'MESH']
        # Blender's Python bmesh has no boolean layers in 4.2, so write through the mesh data.
        bpy.ops.object.mode_set(mode='OBJECT')
        try:
            for obj in objects:
                mesh_model.check_attribute(obj, obj.data, mesh_model.MUSCLE)
                if not self.value:      # clearing ends pairs too (_end_pairs)
                    mesh_model.check_attribute(obj, obj.data, mesh_model.PAIR)
            changed = selected_any = 0
            for obj in objects:
                mesh = obj.data
                selected = np.zeros(len(mesh.edges), dtype=bool)
                mesh.edges.foreach_get("select", selected)
                if not selected.any():
                    continue
                selected_any = True
                muscle = mesh_model.read_muscles(mesh)
                changed += int((muscle[selected] != self.value).sum())
                muscle[selected] = self.value
                mesh_model.write_attribute(mesh, mesh_model.MUSCLE, muscle)
                if not self.value:
                    _end_pairs(mesh, selected)
                mesh.update()
                ensure_muscle_view(obj)
            total = sum(int(mesh_model.read_muscles(o.data).sum()) for o in objects)
        except mesh_model.MeshModelError as e:
            self.report({'ERROR'}, e.message)
            return {'CANCELLED'}
        finally:
            bpy.ops.object.mode_set(mode='EDIT')
        if not selected_any:
            self.report({'WARNING'}, "No edges selected: select the edges to change first")
            return {'CANCELLED'}
        self.report({'INFO'}, f"{changed} edge{'s' * (changed != 1)} changed; "
                              f"{total} muscle{'s' * (total != 1)} now")
        return {'FINISHED'}


def _end_pairs(mesh, edges) -> None:
    """A plain line is in no pair of limbs: end the pairs of `edges` (both edges of each)."""
    ids = mesh_model.read_pairs(mesh)
    ended = ids[edges][ids[edges] != 0]
    if len(ended):
        ids[np.isin(ids, ended)] = 0
        mesh_model.write_attribute(mesh, mesh_model.PAIR, ids)


class CREEPER_OT_mark_muscle(_SetMuscle, bpy.types.Operator):
    """Mark the selected edges as muscles: lines whose length the evolved network drives"""
    bl_idname = "creeper.mark_muscle"
    bl_label = "Mark Muscle"
    value = True


class CREEPER_OT_clear_muscle(_SetMuscle, bpy.types.Operator):
    """Make the selected edges plain lines again (kept at their drawn length), ending their
    pairs of limbs"""
    bl_idname = "creeper.clear_muscle"
    bl_label = "Clear Muscle"
    value = False


CLASSES = (CREEPER_OT_check_model, CREEPER_OT_mark_muscle, CREEPER_OT_clear_muscle)

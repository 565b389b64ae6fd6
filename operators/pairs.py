"""Pairs of limbs (paper §7, a symmetric controller): mark two muscle edges as a pair, clear
pairs. The pair ids live in the edge attribute creeper_pair (mesh_model)."""

import bpy
import numpy as np

from . import mesh_model


class _EditPairs:
    """Shared by Mark and Clear: change creeper_pair of the active mesh in edit mode, through the
    mesh data (in 4.2 the edit mesh's attributes are out of Python's reach), and report. Each
    operator's `change(obj, selected, ids, muscle)` changes `ids` in place for the selected edges
    and returns its report: ('INFO', text) when the change is to be written, else ('WARNING' or
    'ERROR', why not)."""
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return context.mode == 'EDIT_MESH' and obj is not None and obj.type == 'MESH'

    def execute(self, context):
        obj = context.active_object
        bpy.ops.object.mode_set(mode='OBJECT')
        try:
            mesh = obj.data
            mesh_model.check_attribute(obj, mesh, mesh_model.PAIR)
            mesh_model.check_attribute(obj, mesh, mesh_model.MUSCLE)
            selected = np.zeros(len(mesh.edges), dtype=bool)
            mesh.edges.foreach_get("select", selected)
            ids = mesh_model.read_pairs(mesh)
            message = self.change(obj, np.flatnonzero(selected).tolist(), ids,
                                  mesh_model.read_muscles(mesh))
            if message[0] == 'INFO':
                mesh_model.write_attribute(mesh, mesh_model.PAIR, ids)
                mesh.update()
        except mesh_model.MeshModelError as e:
            message = 'ERROR', e.message
        finally:
            bpy.ops.object.mode_set(mode='EDIT')
        kind, text = message
        self.report({kind}, text)
        return {'FINISHED'} if kind == 'INFO' else {'CANCELLED'}


def _pairs_now(ids) -> str:
    count = len(np.unique(ids[ids != 0]))
    return f"{count} pair{'s' * (count != 1)} now"


class CREEPER_OT_mark_pair(_EditPairs, bpy.types.Operator):
    """Make the two selected muscle edges a pair of limbs: evolution drives them alike, half a
    stride apart, with shared genes"""
    bl_idname = "creeper.mark_pair"
    bl_label = "Mark Pair"

    def change(self, obj, selected, ids, muscle):
        if len(selected) != 2:
            return 'ERROR', (f"{obj.name}: select exactly two muscle edges to pair, not "
                             f"{len(selected)}")
        plain = [k for k in selected if not muscle[k]]
        if plain:
            return 'ERROR', (f"{obj.name}: edge {plain[0]} is not a muscle; only muscles are "
                             "pairs of limbs (Mark Muscle first)")
        a, b = selected
        if ids[a] != 0 and ids[a] == ids[b]:
            return 'INFO', f"edges {a} and {b} are a pair already; {_pairs_now(ids)}"
        ended = sorted({int(ids[k]) for k in selected if ids[k] != 0})
        ids[np.isin(ids, ended)] = 0        # a muscle has one partner: its old pair ends
        ids[selected] = int(ids.max(initial=0)) + 1
        note = f" (their old pair{'s' * (len(ended) > 1)} cleared)" if ended else ""
        return 'INFO', f"edges {a} and {b} are a pair{note}; {_pairs_now(ids)}"


class CREEPER_OT_clear_pair(_EditPairs, bpy.types.Operator):
    """Clear the pairs of the selected edges (both edges of each pair)"""
    bl_idname = "creeper.clear_pair"
    bl_label = "Clear Pair"

    def change(self, obj, selected, ids, muscle):
        if not selected:
            return 'WARNING', "No edges selected: select the edges to change first"
        cleared = np.unique(ids[selected][ids[selected] != 0])
        ids[np.isin(ids, cleared)] = 0
        return 'INFO', (f"{len(cleared)} pair{'s' * (len(cleared) != 1)} cleared; "
                        f"{_pairs_now(ids)}")


CLASSES = (CREEPER_OT_mark_pair, CREEPER_OT_clear_pair)

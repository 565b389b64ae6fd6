"""Keyframes across Blender's Action APIs: an action per animated object, and one linear key per
frame on each of its channels.

Blender 4.2-4.3 keep F-curves on the action; 4.4 introduced slotted actions, where they live in a
channelbag per slot on a keyframe strip, and 5.0 removed `Action.fcurves`.
"""

import bpy
import numpy as np

_LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


def fcurves_for(owner, name: str):
    """A new action on `owner` and the collection its F-curves go in: (action, fcurves)."""
    action = bpy.data.actions.new(name)
    owner.animation_data_create()
    if bpy.app.version < (4, 4, 0):
        owner.animation_data.action = action
        return action, action.fcurves
    slot = action.slots.new(id_type='OBJECT', name=name)   # the owner's name once the bake is in
    owner.animation_data.action = action
    owner.animation_data.action_slot = slot
    strip = action.layers.new("Creeper").strips.new(type='KEYFRAME')
    return action, strip.channelbag(slot, ensure=True).fcurves


def key_channels(fcurves, channels, frames) -> None:
    """One linear key per frame on each (data path, index, values (F,)) channel."""
    co = np.empty((len(frames), 2), dtype=np.float32)
    co[:, 0] = frames
    linear = np.full(len(frames), _LINEAR, dtype=np.int32)
    for path, index, values in channels:
        fcurve = fcurves.new(path, index=index)
        points = fcurve.keyframe_points
        points.add(len(frames))
        co[:, 1] = values
        points.foreach_set("co", co.ravel())
        points.foreach_set("interpolation", linear)
        fcurve.update()

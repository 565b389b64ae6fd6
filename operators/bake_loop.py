"""A walk cycle's Action as Blender plays and exports a loop: the Manual Frame Range of one loop,
the Cyclic Animation flag, a Cycles F-modifier on every channel (Repeat with Offset where the
channel travels, so the root walks on), a fake user, and an NLA track of its own."""

import bpy


def make_loop(action, fcurves, first: int, frame_count: int, travelling=()) -> None:
    """Make `action` loop over frames first ... first + frame_count (its last key equal to its
    first); `travelling` holds the (data path, index) of channels that repeat with offset."""
    action.use_frame_range = True
    action.frame_start, action.frame_end = first, first + frame_count
    action.use_cyclic = True
    action.use_fake_user = True
    travelling = set(travelling)
    for fcurve in fcurves:
        cycles = fcurve.modifiers.new('CYCLES')
        if (fcurve.data_path, fcurve.array_index) in travelling:
            cycles.mode_before = cycles.mode_after = 'REPEAT_OFFSET'


def push_to_nla(owner, action, first: int):
    """A new NLA track on `owner`, named after `action`, holding one strip of it from `first`;
    the action stays the active one, so the loop plays on forever (its Cycles modifiers) until
    the animator mixes it in the NLA."""
    track = owner.animation_data.nla_tracks.new()
    track.name = action.name
    strip = track.strips.new(action.name, first, action)
    if bpy.app.version >= (4, 4, 0):
        strip.action_slot = owner.animation_data.action_slot
    return track

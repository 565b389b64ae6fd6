"""A walk cycle's Action as Blender plays and exports a loop: the Manual Frame Range of one loop,
the Cyclic Animation flag, a Cycles F-modifier on every channel (Repeat with Offset where the
channel travels, so the root walks on), a fake user, and an NLA track of its own."""

import bpy


def make_loop(action, fcurves, first: int, frame_count: int, travelling=(),
              keep: bool = True) -> None:
    """Make `action` loop over frames first ... first + frame_count (its last key equal to its
    first); `travelling` holds the (data path, index) of channels that repeat with offset, and
    `keep` gives the action a fake user (a gait to keep, even on no rig)."""
    action.use_frame_range = True
    action.frame_start, action.frame_end = first, first + frame_count
    action.use_cyclic = True
    action.use_fake_user = keep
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


_STRIP_SETTINGS = ("action_frame_start", "action_frame_end", "scale", "repeat", "blend_type",
                   "extrapolation", "blend_in", "blend_out", "use_reverse", "mute")
"""What kept_tracks keeps of a strip besides its name, start, action and slot (in this order:
the action's range before the scale and repeat that stretch it)."""


def kept_tracks(previous) -> list[dict]:
    """The NLA tracks of the rig in a bake's `previous` blocks (as bake_ids found them) whose
    strips play actions that are not part of that bake (a gait whose Action the animator renamed
    to keep it, or an Action of their own), as plain data for restore_tracks: re-baking
    replaces the creature's own cycle, not the gaits beside it."""
    rigs = [block for block in previous if isinstance(block, bpy.types.Object)
            and block.type == 'ARMATURE' and block.animation_data is not None]
    kept = []
    for rig in rigs:
        for track in rig.animation_data.nla_tracks:
            strips = [{"name": strip.name, "start": strip.frame_start, "action": strip.action,
                       "slot": getattr(strip, "action_slot", None),
                       "settings": {key: getattr(strip, key) for key in _STRIP_SETTINGS}}
                      for strip in track.strips
                      if strip.action is not None and strip.action not in previous]
            if strips:
                kept.append({"name": track.name, "mute": track.mute, "strips": strips})
    return kept


def restore_tracks(owner, kept) -> None:
    """Put tracks as kept_tracks described them on `owner` (a new rig of the same bones)."""
    for described in kept:
        track = owner.animation_data.nla_tracks.new()
        track.name, track.mute = described["name"], described["mute"]
        for item in described["strips"]:
            strip = track.strips.new(item["name"], int(round(item["start"])), item["action"])
            if item["slot"] is not None:
                strip.action_slot = item["slot"]
            for key, value in item["settings"].items():
                setattr(strip, key, value)

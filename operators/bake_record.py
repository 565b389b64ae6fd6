"""The bookkeeping of what a bake made: every object and datablock a bake creates is listed in
its creature's bake settings and carries the custom property BAKE_OF pointing at its creature.
Re-baking removes exactly those that are both (a copy of a baked object is listed nowhere), plus
the creature's Armature modifier and the vertex groups named after the bones. A copy of the
creature lists blocks that say they are its original's: its bake is every block that says it is
the copy's (see bake_ids)."""

import bpy

from .mesh_model import BAKE_MODIFIER as MODIFIER

BAKE_OF = "creeper_bake_of"

_KIND_OF = {'OBJECT': "objects", 'ARMATURE': "armatures", 'MESH': "meshes", 'CAMERA': "cameras",
            'LIGHT': "lights", 'ACTION': "actions", 'NODETREE': "node_groups",
            'MATERIAL': "materials"}
"""The bpy.data collection of each kind of datablock a bake creates, by ID.id_type."""


def tag(block, creature):
    """Mark `block` as made by `creature`'s bake, and list it in the creature's bake."""
    block[BAKE_OF] = creature
    item = creature.creeper_bake.created.add()
    item.kind, item.block = _KIND_OF[block.id_type], block.name
    return block


def replace_bake(creature, scene, previous, build):
    """Build a new bake of `creature` with `build()`, which tags what it makes, then remove the
    `previous` one (as bake_ids found it) and list the new one alone; returns what build()
    returned. If build() fails, whatever it made so far goes and the previous bake stays as it
    was."""
    bake_settings = creature.creeper_bake
    listed = bake_settings.created
    kept = len(listed)
    # The previous bake steps out of the way of the names the new one is made with (Blender
    # would give those a ".001", and cut a long name to fit it), and takes them back if the new
    # one fails.
    names = [block.name for block in previous]
    for k, block in enumerate(previous):
        block.name = f"creeper-replaced-{k}"
    try:
        result = build()
    except BaseException:
        bpy.data.batch_remove([b for b in _blocks_of(list(listed)[kept:]) if b is not None])
        forget_since(listed, kept)
        for block, name in zip(previous, names):
            block.name = name
        raise
    built = _blocks_of(list(listed)[kept:])
    remove_bake(creature, scene, previous)
    listed.clear()
    for block in built:
        item = listed.add()
        item.kind, item.block = _KIND_OF[block.id_type], block.name
    bake_settings.baked_for = creature.name
    return result


def forget_since(listed, kept: int) -> None:
    """Drop the items a bake list got after its first `kept`."""
    while len(listed) > kept:
        listed.remove(kept)


def _blocks_of(items):
    """The datablocks of this file that bake-list items name (None for those gone)."""
    return [getattr(bpy.data, item.kind).get((item.block, None)) for item in items]


def bake_ids(creature) -> list:
    """Every datablock the last bake of `creature` created that is still there. Where there is
    no list of its own, every block that says it is the creature's: a file baked before bakes
    were listed has an empty list, and a copy of a baked creature (a Full Copy of its scene, or
    Shift+D of it with its bake) lists its original's blocks, while Blender made the copies of
    the bake's blocks, copied with it, say they are the copy's. A list of the creature's own
    whose blocks are all gone names no bake: what else says it is the creature's are copies the
    user made."""
    bake_settings = creature.creeper_bake
    created = bake_settings.created
    found = [block for block in _blocks_of(created) if block is not None]
    listed = [block for block in found if block.get(BAKE_OF) == creature]
    # A copy has the list under another name (Blender names every object apart); so does the
    # creature renamed since, which then counts as a copy: only its own copies are at stake.
    own_list = created and bake_settings.baked_for == creature.name and not any(
        isinstance(block.get(BAKE_OF), bpy.types.Object) for block in found)
    if listed or own_list:
        return listed
    return [block for kind in _KIND_OF.values() for block in getattr(bpy.data, kind)
            if block.get(BAKE_OF) == creature]


def _camera_before(scene, name):
    """The scene camera a bake replaced, by its name then; renamed since, the scene's one camera
    that no bake made, if it has just one."""
    camera = scene.objects.get(name)
    if camera is None:
        own = [obj for obj in scene.objects if obj.type == 'CAMERA' and BAKE_OF not in obj]
        camera = own[0] if len(own) == 1 else None
    return camera


def remove_bake(creature, scene, blocks) -> None:
    """Undo what the bake made of `blocks` (its datablocks, as bake_ids found them) did to the
    creature and the scene's camera, and delete those blocks; nothing else."""
    if scene.camera is not None and scene.camera in blocks:
        scene.camera = _camera_before(scene, creature.creeper_bake.replaced_camera)
    names = set()
    for block in blocks:
        if isinstance(block, bpy.types.Armature):
            names.update(bone.name for bone in block.bones)
    for modifier in list(creature.modifiers):
        # Also a copied creature's binding to its original's rig, or to a rig since removed.
        copied = modifier.name.startswith(MODIFIER) and (modifier.object is None
                                                         or BAKE_OF in modifier.object)
        if modifier.type == 'ARMATURE' and (modifier.object in blocks or copied):
            creature.modifiers.remove(modifier)
    for group in list(creature.vertex_groups):
        if group.name in names:
            creature.vertex_groups.remove(group)
    bpy.data.batch_remove(blocks)

"""The per-creature bake settings (`Object.creeper_bake`), saved in the .blend: what to bake, on
which ground, with what around it, and the list of what the last bake made."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

LAST_FRAME = bpy.types.Scene.bl_rna.properties["frame_end"].hard_max
"""Blender's last frame: a scene's range cannot reach past it, so neither may a bake."""


class CREEPER_PG_baked(bpy.types.PropertyGroup):
    """One datablock the creature's last bake made, by name: a pointer would make the bake a
    dependency of the creature, appended with it into other files."""
    kind: StringProperty()
    """Its bpy.data collection ("objects", "meshes", ...)."""
    block: StringProperty()


class CREEPER_PG_bake(bpy.types.PropertyGroup):
    length: EnumProperty(
        name="Length",
        items=(('SECONDS', "Seconds", "Bake the chosen number of seconds from the start frame"),
               ('SCENE', "Scene Range", "Bake the scene's frame range")),
        default='SECONDS')
    seconds: FloatProperty(name="Seconds", description="Simulated time to bake",
                           default=10.0, min=0.1, soft_max=120.0, unit='TIME_ABSOLUTE')
    start_frame: IntProperty(name="Start Frame", description="Frame of the first key",
                             default=1, min=0, max=LAST_FRAME)
    ground: EnumProperty(
        name="Ground",
        items=(('SEED', "Random Terrain", "Terrain drawn from the seed and the terrain settings "
                "the gait was evolved with"),
               ('FLAT', "Flat", "Level ground at the creature's local Z = 0"),
               ('OBJECT', "Object", "The top of a mesh or curve object where the creature's "
                "drawing plane (its local XZ plane) cuts it")),
        default='SEED')
    terrain_seed: IntProperty(name="Seed", description="Which random terrain", default=0, min=0)
    ground_object: PointerProperty(name="Ground Object", type=bpy.types.Object,
                                   description="Mesh or curve whose top, where the "
                                               "creature's drawing plane cuts it, is the ground")
    camera: BoolProperty(name="Follow Camera", default=True,
                         description="Add a camera that keeps the creature framed, and make it "
                         "the scene camera")
    light: BoolProperty(name="Light", default=True, description="Add a sun lighting the creature")
    created: CollectionProperty(type=CREEPER_PG_baked, options={'HIDDEN'},
                                description="What the last bake made, which baking again removes")
    baked_for: StringProperty(options={'HIDDEN'},
                              description="The creature's name when it made the listed bake: "
                                          "a copy of it has another name")
    replaced_camera: StringProperty(options={'HIDDEN'},
                                    description="The scene camera before the bake's follow "
                                                "camera replaced it, put back when that goes")


CLASSES = (CREEPER_PG_baked, CREEPER_PG_bake)


def register_properties():
    bpy.types.Object.creeper_bake = PointerProperty(type=CREEPER_PG_bake)


def unregister_properties():
    del bpy.types.Object.creeper_bake

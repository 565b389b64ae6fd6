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
    mode: EnumProperty(
        name="Mode",
        items=(('FULL', "Full Take", "Bake the whole simulated run, every frame keyed once"),
               ('CYCLE', "Walk Cycle", "Bake one seamless loop of the gait on flat ground, its "
                "forward travel on a root bone, for the NLA and game engines")),
        default='FULL')
    strides: IntProperty(name="Strides", default=1, min=1, soft_max=4, max=16,
                         description="Strides per loop (a gait that alternates legs may need 2 "
                                     "to repeat)")
    in_place: BoolProperty(name="In Place", default=False,
                           description="Loop without root motion: the creature walks on the "
                                       "spot")
    gait: EnumProperty(
        name="Gait",
        items=(('LATEST', "Latest Champion", "The best of the run's latest generation "
                "(best.json)"),
               ('BEST_EVER', "Best Ever", "The champion of highest fitness in any generation "
                "(best-ever.json): the latest can score less, since every generation, the "
                "elites too, walks new terrain")),
        default='LATEST')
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
    cycle_frames: IntProperty(options={'HIDDEN'},
                              description="Frames per loop of the baked walk cycle (0: the last "
                                          "bake is no cycle)")
    cycle_strides: IntProperty(options={'HIDDEN'})
    cycle_period_s: FloatProperty(options={'HIDDEN'}, description="Seconds of one stride")
    cycle_period_frames: FloatProperty(options={'HIDDEN'}, description="Frames of one stride")
    cycle_stride_m: FloatProperty(options={'HIDDEN'}, description="Metres forward per stride")
    cycle_speed_m_s: FloatProperty(options={'HIDDEN'}, description="Metres per second")
    cycle_closure_pct: FloatProperty(options={'HIDDEN'},
                                     description="The loop's seam jump before it was closed, "
                                                 "in % of the body length")
    cycle_confirmed_by: StringProperty(options={'HIDDEN'},
                                       description="The independent estimates of the period "
                                                   "that confirm it within a frame (empty: "
                                                   "neither, a gait that barely repeats)")
    replaced_camera: StringProperty(options={'HIDDEN'},
                                    description="The scene camera before the bake's follow "
                                                "camera replaced it, put back when that goes")


CLASSES = (CREEPER_PG_baked, CREEPER_PG_bake)


def register_properties():
    bpy.types.Object.creeper_bake = PointerProperty(type=CREEPER_PG_bake)


def unregister_properties():
    del bpy.types.Object.creeper_bake

"""The objects of a bake, from its simulated frames: an armature with one bone per line, keyed on
every frame (the pose from bake_rig); the ground it walked on; a render body (the stick figure
has no faces, so nothing of it would show in a render); and, as options, a follow camera and a
light. Each is tagged as the creature's bake (bake_record) and parented to the creature."""

import math

import bpy
import numpy as np
from mathutils import Euler, Vector

from ..creeper_addon.bake_camera import follow_camera, sun_location
from ..creeper_addon.bake_cycle import (ROOT_BONE, forward_channel, loop_camera_path, odd_turns,
                                        root_bone_ends, root_location, z_angles)
from ..creeper_addon.bake_ground import ground_strip
from ..creeper_addon.bake_rig import bone_names, bone_pose, vertex_owners
from ..creeper_addon.bake_space import creature_size, to_local
from .bake_loop import make_loop, push_to_nla, restore_tracks
from .bake_record import tag
from .keyframes import fcurves_for, key_channels
from .mesh_model import BAKE_MODIFIER as MODIFIER, metres_per_unit
from .node_tubes import geometry_tree, muscle_flag, tubes_along_edges


def build(context, creature, settings, baked):
    """Every object of the bake, beside the creature's previous bake: (rig, camera or None).
    The previous rig's NLA tracks of other gaits (baked["kept_tracks"], bake_loop.kept_tracks)
    go on the new rig. A walk cycle's bake (baked["loop"], bake_cycle.LoopFrames; its frames as
    seen are baked["frames"]) has a looping rig, a camera that walks on with it, and flat ground
    for the travel of baked["ground_s"] seconds."""
    model, frames, start, fps = baked["model"], baked["frames"], baked["start"], baked["fps"]
    loop = baked.get("loop")
    size = creature_size(model, metres_per_unit())
    rig = build_rig(creature, model, frames, start, loop, size)
    restore_tracks(rig, baked.get("kept_tracks", ()))
    if loop is not None or settings.ground != 'OBJECT':
        reach = (3.0 if settings.camera else 1.0) * size
        travel = 0.0 if loop is None else (
            baked["ground_s"] * fps / (len(frames) - 1) * loop.root[-1, 0])
        build_ground(creature, baked["terrain_points"],
                     (frames[..., 0].min() + min(travel, 0.0) - reach,
                      frames[..., 0].max() + max(travel, 0.0) + reach), size)
    build_body(creature, rig, 0.02 * size)
    camera = (build_camera(context, creature, frames, fps, start, size, loop)
              if settings.camera else None)
    if settings.light:
        build_light(creature, frames, size)
    return rig, camera


def _link(obj, creature):
    """Into the creature's first collection in this view layer (else the scene's own), as a
    child of the creature at its origin: moving, keying or parenting the creature carries the
    bake along, and the rig deforms it in its own space whatever its transform."""
    top = bpy.context.view_layer.layer_collection
    usable, layers = {top.collection}, list(top.children)
    while layers:                   # not in an excluded collection: the view layer must hold it
        layer = layers.pop()
        if not layer.exclude:
            usable.add(layer.collection)
            layers.extend(layer.children)
    home = next((c for c in creature.users_collection if c in usable), top.collection)
    home.objects.link(obj)
    obj.parent = creature
    return obj


def _object(creature, name, data):
    """A new object of the creature's bake, linked as _link does."""
    return _link(tag(bpy.data.objects.new(f"{creature.name} {name}", data), creature), creature)


def build_rig(creature, model, frames, start, loop=None, size=1.0):
    """The armature, keyed on every frame (bind_rig binds the creature to it). With `loop` (a
    walk cycle's bake_cycle.LoopFrames), its line bones are children of a root bone carrying the
    loop's root motion (none in place) and keyed with its in-place frames, and the action loops
    (bake_loop)."""
    names = bone_names(model)
    data = tag(bpy.data.armatures.new(f"{creature.name} Gait"), creature)
    data.display_type = 'STICK'
    rig = _object(creature, "Gait", data)
    rig.show_in_front = True
    if loop is not None:
        # Made for export, and FBX cannot import a mesh that is the parent of its own armature:
        # the loop's rig follows the creature by a constraint instead.
        rig.parent = None
        follow = rig.constraints.new('COPY_TRANSFORMS')
        follow.name, follow.target = "Creeper Follow", creature

    rest_points = to_local(model.points)
    # Bones are made in edit mode, which mode_set enters on the context's active object (and its
    # edit object, the view layer's active one): the rig's, whatever the caller's context holds
    # (a script's temp_override of the creature, say).
    bpy.context.view_layer.objects.active = rig
    with bpy.context.temp_override(active_object=rig, object=rig):
        bpy.ops.object.mode_set(mode='EDIT')
        try:
            root = None
            if loop is not None:
                root = data.edit_bones.new(ROOT_BONE)
                root.head, root.tail = root_bone_ends(size)
                root.align_roll((0.0, -1.0, 0.0))
                root.use_deform = False
            for name, (i, j) in zip(names, model.lines.tolist()):
                bone = data.edit_bones.new(name)
                bone.head, bone.tail = rest_points[i], rest_points[j]
                bone.align_roll((0.0, -1.0, 0.0))
                bone.parent = root
        finally:
            bpy.ops.object.mode_set(mode='OBJECT')

    rest = np.array([np.array(data.bones[name].matrix_local) for name in names])
    pose = bone_pose(model, frames if loop is None else loop.frames, rest)
    action, fcurves = fcurves_for(rig, f"{creature.name} {'Gait' if loop is None else 'Walk'}")
    tag(action, creature)
    channels, travelling = [], []
    # A loop's bone that turns round an odd number of times is keyed by its angle (bake_cycle).
    spinning = odd_turns(pose.quaternion) if loop is not None else np.zeros(len(names), bool)
    angles = z_angles(pose.quaternion[:, spinning], rest[spinning]) if spinning.any() else None
    for b, name in enumerate(names):
        bone = f'pose.bones["{name}"]'
        channels += [(f"{bone}.location", k, pose.location[:, b, k]) for k in range(3)]
        if spinning[b]:
            rig.pose.bones[name].rotation_mode = 'XYZ'
            channels.append((f"{bone}.rotation_euler", 2,
                             angles[:, int(np.count_nonzero(spinning[:b]))]))
            travelling.append((f"{bone}.rotation_euler", 2))
        else:
            channels += [(f"{bone}.rotation_quaternion", k, pose.quaternion[:, b, k])
                         for k in range(4)]
        channels.append((f"{bone}.scale", 1, pose.stretch[:, b]))
    if loop is not None and loop.root.any():
        root_rest = np.array(data.bones[ROOT_BONE].matrix_local)
        location = root_location(loop.root, root_rest)
        path = f'pose.bones["{ROOT_BONE}"].location'
        channels += [(path, k, location[:, k]) for k in range(3)]
        travelling.append((path, forward_channel(root_rest)))
    key_channels(fcurves, channels, start + np.arange(len(frames)))
    if loop is not None:
        make_loop(action, fcurves, start, len(frames) - 1, travelling)
        push_to_nla(rig, action, start)
    return rig


def bind_rig(creature, model, rig) -> None:
    """The creature deformed by the rig: each vertex follows, fully, the first bone it is an end
    of."""
    owner = vertex_owners(model)
    for b, name in enumerate(bone_names(model)):
        # A group already named after a bone would pull its vertices too: the bone's is fresh.
        if name in creature.vertex_groups:
            creature.vertex_groups.remove(creature.vertex_groups[name])
        group = creature.vertex_groups.new(name=name)
        members = np.flatnonzero(owner == b).tolist()
        if members:
            group.add(members, 1.0, 'REPLACE')
    # First in the stack: whatever the animator added after it sees the moving stick figure.
    modifier = creature.modifiers.new(MODIFIER, 'ARMATURE')
    modifier.object = rig
    creature.modifiers.move(len(creature.modifiers) - 1, 0)


GROUND_SHADES = (("Ground", (0.62, 0.60, 0.50, 1.0)), ("Ground Tile", (0.55, 0.53, 0.44, 1.0)),
                 ("Ground Dark", (0.33, 0.42, 0.26, 1.0)),
                 ("Ground Dark Tile", (0.29, 0.37, 0.23, 1.0)))
"""The ground's materials, in the order of bake_ground's shades: light and dark metres, each in
two tiles. Face materials, not a colour attribute: Workbench's Material colour (the viewport's
and the demo's) keeps the body's red muscles, which its Attribute colour would lose."""


def build_ground(creature, terrain_points, x_range, size):
    """A solid-looking strip along the walked stretch of the terrain, in the creature's frame,
    chequered every metre."""
    strip = ground_strip(terrain_points, x_range, size, 1.0 / metres_per_unit())
    mesh = tag(bpy.data.meshes.new(f"{creature.name} Ground"), creature)
    mesh.from_pydata(strip.vertices.tolist(), [], strip.quads.tolist())
    for what, colour in GROUND_SHADES:
        mesh.materials.append(_material(creature, what, colour))
    mesh.polygons.foreach_set("material_index", strip.shades.astype(np.int32))
    return _object(creature, "Ground", mesh)


def _material(creature, what, color):
    material = tag(bpy.data.materials.new(f"{creature.name} {what}"), creature)
    material.diffuse_color = color
    if material.node_tree is None:  # before 5.0 a new material has no nodes until asked
        material.use_nodes = True
    shader = material.node_tree.nodes.get("Principled BSDF")
    if shader is not None:
        shader.inputs["Base Color"].default_value = color
    return material


def build_body(creature, rig, radius):
    """A render-only object sharing the creature's mesh and rig: tubes along the deformed edges
    (muscles red), balls at the vertices. The creature itself stays a bare stick figure."""
    tree, stick, out = geometry_tree(f"{creature.name} Body")
    tag(tree, creature)
    nodes, links = tree.nodes, tree.links
    muscle = muscle_flag(tree)
    other = nodes.new("FunctionNodeBooleanMath")
    other.operation = 'NOT'
    links.new(muscle.outputs["Attribute"], other.inputs[0])
    circle = nodes.new("GeometryNodeCurvePrimitiveCircle")
    circle.inputs["Resolution"].default_value = 8
    circle.inputs["Radius"].default_value = radius
    join = nodes.new("GeometryNodeJoinGeometry")
    red = _material(creature, "Muscle", (0.75, 0.06, 0.04, 1.0))
    body_color = _material(creature, "Body", (0.85, 0.55, 0.15, 1.0))
    # Muscles and the other lines as separate tubes, each selection exact on its edges.
    for selection, material in ((muscle.outputs["Attribute"], red), (other.outputs[0], body_color)):
        links.new(tubes_along_edges(tree, stick.outputs["Geometry"], selection,
                                    circle.outputs["Curve"], material), join.inputs["Geometry"])
    ball = nodes.new("GeometryNodeMeshUVSphere")
    ball.inputs["Segments"].default_value = 12
    ball.inputs["Rings"].default_value = 6
    ball.inputs["Radius"].default_value = 1.6 * radius
    joints = nodes.new("GeometryNodeInstanceOnPoints")
    links.new(stick.outputs["Geometry"], joints.inputs["Points"])
    links.new(ball.outputs["Mesh"], joints.inputs["Instance"])
    real = nodes.new("GeometryNodeRealizeInstances")
    links.new(joints.outputs["Instances"], real.inputs["Geometry"])
    paint = nodes.new("GeometryNodeSetMaterial")
    paint.inputs["Material"].default_value = body_color
    links.new(real.outputs["Geometry"], paint.inputs["Geometry"])
    links.new(paint.outputs["Geometry"], join.inputs["Geometry"])
    links.new(join.outputs["Geometry"], out.inputs["Geometry"])
    body = _object(creature, "Body", creature.data)
    body.modifiers.new(MODIFIER, 'ARMATURE').object = rig
    body.modifiers.new("Creeper Body", 'NODES').node_group = tree
    body.hide_select = True
    return body


def build_camera(context, creature, frames, fps, start, size, loop=None):
    """A camera that follows the creature (bake_camera.follow_camera; bake() makes it the
    scene's); a walk cycle's (`loop`) walks on with its root, repeating with offset."""
    data = tag(bpy.data.cameras.new(f"{creature.name} Camera"), creature)
    data.lens = 50.0
    render = context.scene.render
    aspect = (render.resolution_x * render.pixel_aspect_x) / (
        render.resolution_y * render.pixel_aspect_y)
    if loop is None:
        framing = follow_camera(frames, fps, aspect, data.sensor_width, data.lens, size)
        path = framing.path
    else:
        framing = follow_camera(loop.frames, fps, aspect, data.sensor_width, data.lens, size)
        path = loop_camera_path(framing.path, loop.root)
    data.clip_end = max(100.0, 10.0 * framing.distance)
    camera = _object(creature, "Camera", data)
    # In the creature's space, as the camera is its child.
    camera.rotation_euler = Euler((math.pi / 2 - framing.pitch, 0.0, 0.0))
    if creature.matrix_world.is_negative:
        camera.scale.x = -1.0         # a mirrored parent would mirror the picture
    camera.location = Vector(path[0])
    action, fcurves = fcurves_for(camera, f"{creature.name} Camera")
    tag(action, creature)
    key_channels(fcurves, [("location", k, path[:, k]) for k in range(3)],
                 start + np.arange(len(frames)))
    if loop is not None:
        # The camera's loop is the shot's, not a gait to keep.
        make_loop(action, fcurves, start, len(frames) - 1, [("location", 0)], keep=False)
    return camera


def build_light(creature, frames, size):
    """A sun from the camera's side and above, so the front of the figure is lit."""
    data = tag(bpy.data.lights.new(f"{creature.name} Sun", 'SUN'), creature)
    data.energy = 3.0
    light = _object(creature, "Sun", data)
    light.rotation_euler = Euler((math.radians(50.0), 0.0, math.radians(25.0)))
    light.location = Vector(sun_location(frames, size))
    return light

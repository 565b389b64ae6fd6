"""creeper.bake: the creature's best gait as keyframed armature animation (DESIGN.md §6).

The engine simulates; this module only turns its trajectory into Blender data: an armature with one
bone per line, keyed on every frame; the drawn mesh bound to it; the ground it walked on; a render
body (the stick figure has no faces, so nothing of it would show in a render); and, as options, a
follow camera and a light.

The rig is exact, not approximate: every bone is unparented and keyed with location, rotation
(about the axis normal to the drawing plane) and stretch along its length, so its deformation takes
its drawn head to point i's simulated position and its drawn tail to point j's. Each vertex is
weighted fully to one bone it is an end of, so it lands on its simulated point at every key.

Every object and datablock a bake creates is listed in its creature's bake settings and carries
the custom property BAKE_OF pointing at its creature: re-baking removes exactly those that are both
(a copy of a baked object is listed nowhere), plus the creature's Armature modifier and the vertex
groups named after the bones. A copy of the creature lists blocks that say they are its
original's: its bake is every block that says it is the copy's (see bake_ids).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time

import bpy
import numpy as np
from mathutils import Euler, Vector

from ..creeper_addon.genome import GenomeError, genome_from_dict
from ..creeper_addon.replay import replay_for
from ..creeper_addon.simulate import PhysicsParams, simulate_trajectory
from ..creeper_addon.terrain import (Terrain, TerrainError, TerrainParams, check_under,
                                     flat_terrain, random_terrain)
from .mesh_model import (BAKE_MODIFIER as MODIFIER, MUSCLE, MeshModelError, decimal, mesh_terms,
                         metres_per_unit, model_from_object)

BAKE_OF = "creeper_bake_of"
LAST_FRAME = bpy.types.Scene.bl_rna.properties["frame_end"].hard_max
"""Blender's last frame: a scene's range cannot reach past it, so neither may a bake."""

SAME_X = 1e-9
"""metres: ground profile points closer than this along x are one."""
STEP_SHIFT = 1e-3
"""Where a ground profile jumps, its lower side's point moves this share of its segment along,
so that x keeps increasing."""
CAMERA_PITCH = math.radians(12.0)
"""The follow camera looks down this much, so the ground's top shows."""
CAMERA_SMOOTHING = 1.0
"""seconds: the follow camera tracks the creature's centre averaged over this window."""
CAMERA_MARGIN = 1.15
"""The follow camera's picture is this much wider than the creature's farthest reach."""


class BakeError(Exception):
    """Input the bake cannot use; the message is what the user reads."""


previews = {}
"""Live previews by the session_uid of the creature whose mesh they are moving (see preview.py):
while one runs, the mesh is not the drawn creature, so nothing may bake from it."""


def bone_names(model) -> list[str]:
    """One bone per line, named after its two points."""
    return [f"p{i}-p{j}" for i, j in model.lines.tolist()]


# --- what to simulate ------------------------------------------------------------------------

def stored_genome(creature, model):
    """The creature's best genome (final, or best so far) as stored by creeper.evolve."""
    text = creature.creeper.best_genome
    if not text.strip():
        raise BakeError(f"{creature.name} has no evolved gait yet: run Evolve Gait first")
    try:
        genome = genome_from_dict(json.loads(text), model, where=f"{creature.name}'s best genome")
    except json.JSONDecodeError as e:
        raise BakeError(f"{creature.name}'s stored genome is not valid JSON ({e})") from None
    except GenomeError as e:
        raise BakeError(str(e)) from None
    return genome


def ground_profile(ground, creature, depsgraph) -> Terrain:
    """A mesh or curve object's ground in the creature's drawing plane (its local XZ plane):
    the top of where the evaluated geometry (modifiers applied, curves as their mesh) crosses
    that plane."""
    if ground.type not in {'MESH', 'CURVE'}:
        raise BakeError(f"ground object {ground.name} is not a mesh or a curve "
                        f"(it is of type {ground.type.lower()})")
    evaluated = ground.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        # In Blender's own types, which foreach_get copies at once (others go value by value).
        co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
        edges = np.empty(len(mesh.edges) * 2, dtype=np.int32)
        mesh.edges.foreach_get("vertices", edges)
        mesh.calc_loop_triangles()
        triangles = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", triangles)
    finally:
        evaluated.to_mesh_clear()
    to_creature = np.array(creature.matrix_world.inverted() @ ground.matrix_world)
    co = co.reshape(-1, 3).astype(np.float64)
    local = (co @ to_creature[:3, :3].T + to_creature[:3, 3]) * metres_per_unit()
    a, b = cross_section(local, edges.reshape(-1, 2), triangles.reshape(-1, 3))
    if not len(a):
        raise BakeError(f"ground object {ground.name} does not cross {creature.name}'s drawing "
                        "plane (its local XZ plane), so there is no ground under it: move it "
                        "to cross that plane under the creature")
    points = upper_envelope(a, b)
    if len(points) < 2 or np.ptp(points[:, 0]) <= 1e-6:
        raise BakeError(f"ground object {ground.name} has no extent along {creature.name}'s "
                        "X axis, so it has no profile to walk on")
    return Terrain(points, source=f"ground object {ground.name}")


def cross_section(points, edges, triangles):
    """Where a mesh crosses the plane y = 0, as segments from a to b, each (N, 2) of (x, z):
    the cuts of its triangles with vertices on both sides, and its edges lying in the plane (a
    curve drawn in it, a face's border). `points` (V, 3), `edges` (E, 2) and `triangles` (T, 3)
    vertex indices."""
    # Vertices within rounding of the plane lie in it: taken to the creature's frame, a curve
    # drawn in the plane is seldom exactly in it.
    near = 1e-6 * max(1.0, float(np.abs(points).max(initial=0.0)))
    side = (np.sign(points[:, 1]) * (np.abs(points[:, 1]) > near)).astype(np.int8)
    xz = points[:, [0, 2]]
    # A triangle's own edges too: a quad the plane cuts along its diagonal is two triangles,
    # each with only an edge in the plane, and that diagonal is no edge of the mesh.
    edges = np.concatenate([edges, triangles[:, [0, 1]], triangles[:, [1, 2]],
                            triangles[:, [2, 0]]])
    lying = edges[(side[edges] == 0).all(axis=1)]
    sides = side[triangles]
    cut = triangles[(sides.min(axis=1) < 0) & (sides.max(axis=1) > 0)]
    # Each such triangle meets the plane in two points: at a vertex in it, or where an edge with
    # its ends on both sides crosses it. Each edge is taken from its lower vertex index, so that
    # the two triangles sharing it get the very same point.
    after = np.roll(cut, -1, axis=1)
    lo, hi = np.minimum(cut, after), np.maximum(cut, after)
    crosses = side[lo] * side[hi] < 0
    y_lo = points[lo, 1]
    t = y_lo / np.where(crosses, y_lo - points[hi, 1], 1.0)
    candidates = np.concatenate([xz[cut], xz[lo] + t[..., None] * (xz[hi] - xz[lo])], axis=1)
    valid = np.concatenate([side[cut] == 0, crosses], axis=1)
    rows = np.arange(len(cut))
    first, last = valid.argmax(axis=1), valid.shape[1] - 1 - valid[:, ::-1].argmax(axis=1)
    return (np.concatenate([xz[lying[:, 0]], candidates[rows, first]]),
            np.concatenate([xz[lying[:, 1]], candidates[rows, last]]))


def upper_envelope(a, b):
    """The highest of the segments from a to b ((N, 2) of (x, z)) at every x they cover, as a
    polyline with increasing x; segments with no width (walls seen edge-on) cover none. Where
    the highest jumps (one surface ending above another), both heights are kept, the lower
    STEP_SHIFT of its segment away."""
    swap = (a[:, 0] > b[:, 0])[:, None]
    a, b = np.where(swap, b, a), np.where(swap, a, b)
    wide = b[:, 0] > a[:, 0]
    a, b = a[wide], b[wide]
    if not len(a):
        return np.empty((0, 2))
    slope = (b[:, 1] - a[:, 1]) / (b[:, 0] - a[:, 0])
    xs = np.unique(np.concatenate([a[:, 0], b[:, 0]]))
    while True:
        # Every (segment, interval between consecutive xs it spans) pair, and the segment's
        # heights at the interval's ends.
        first = np.searchsorted(xs, a[:, 0])
        span = np.searchsorted(xs, b[:, 0]) - first
        seg = np.repeat(np.arange(len(a)), span)
        interval = np.arange(len(seg)) - np.repeat(np.cumsum(span) - span - first, span)
        left = a[seg, 1] + slope[seg] * (xs[interval] - a[seg, 0])
        right = a[seg, 1] + slope[seg] * (xs[interval + 1] - a[seg, 0])
        # Per interval, the highest at its left end (on a tie, the one rising more) and at its
        # right end: last of each interval's run.
        by_left = np.lexsort((right, left, interval))
        by_right = np.lexsort((left, right, interval))
        ends = np.flatnonzero(np.diff(interval[by_left], append=-1))
        top_left, top_right = by_left[ends], by_right[ends]
        k = interval[top_left]
        # Two segments on top at the two ends cross in between, where the envelope bends: a
        # new x, until every interval has one segment on top.
        above = left[top_left] - left[top_right]
        below = right[top_left] - right[top_right]
        bends = above - below > 0
        x = xs[k] + above / np.where(bends, above - below, 1.0) * (xs[k + 1] - xs[k])
        new = x[bends & (x > xs[k] + SAME_X) & (x < xs[k + 1] - SAME_X)]
        if not len(new):
            break
        xs = np.union1d(xs, new)
    x0, x1, z0, z1 = xs[k], xs[k + 1], left[top_left], right[top_right]
    shift = STEP_SHIFT * (x1 - x0)
    joined = k[1:] == k[:-1] + 1
    down = np.concatenate([[False], joined & (z1[:-1] > z0[1:] + SAME_X)])
    up = np.concatenate([joined & (z0[1:] > z1[:-1] + SAME_X), [False]])
    starts = np.column_stack([x0 + down * shift, z0 + down * STEP_SHIFT * (z1 - z0)])
    ends = np.column_stack([x1 - up * shift, z1 - up * STEP_SHIFT * (z1 - z0)])
    points = np.stack([starts, ends], axis=1).reshape(-1, 2)
    return points[np.concatenate([[True], np.diff(points[:, 0]) > SAME_X])]


def bake_terrain(settings, terrain_params, creature, model, depsgraph) -> Terrain:
    """The ground chosen in the creature's bake settings, in its drawing plane."""
    if settings.ground == 'FLAT':
        return flat_terrain(model)
    if settings.ground == 'SEED':
        try:
            return random_terrain(terrain_params, settings.terrain_seed)
        except TerrainError as e:
            raise BakeError(f"{creature.name}'s terrain settings: {e}") from None
    if settings.ground_object is None:
        raise BakeError("ground is set to an object, but no ground object is chosen")
    if settings.ground_object == creature:
        raise BakeError(f"{creature.name} cannot be its own ground")
    try:
        return ground_profile(settings.ground_object, creature, depsgraph)
    except TerrainError as e:
        raise BakeError(str(e)) from None


def settings_warnings(creature, terrain: TerrainParams | None, physics: PhysicsParams,
                      source: str) -> list[str]:
    """Warnings for the replay's terrain (None: not a random terrain) and physics settings that
    are not those the Terrain and Physics panels show."""
    panel = creature.creeper

    def differs(params):
        # The fields the panel has, its float32 values as the decimals shown, as the evolution
        # is given them.
        shown = {f.name: getattr(panel, f.name) for f in dataclasses.fields(params)
                 if f.name in panel.bl_rna.properties}
        return any(getattr(params, name) != (decimal(v) if isinstance(v, float) else v)
                   for name, v in shown.items())
    out = []
    if terrain is not None and differs(terrain):
        out.append(f"{creature.name}: warning: the random terrain is drawn from {source} (bump "
                   f"height {terrain.bump_height:g} m, bump length {terrain.bump_length:g} m, "
                   f"roughness {terrain.roughness:g}, slope {terrain.slope:g}°), not from the "
                   "Terrain panel's")
    if differs(physics):
        out.append(f"{creature.name}: warning: the physics follows {source} (gravity "
                   f"{physics.gravity:g} m/s², drag {physics.drag:g} 1/s, self-collision "
                   f"{'on' if physics.self_collision else 'off'}), not the Physics panel's")
    return out


def bake_span(settings, scene) -> tuple[int, int, float]:
    """(first frame, frame count, frames per second): the scene's frame rate, and its frame range
    or the chosen seconds from the chosen start frame."""
    fps = scene.render.fps / scene.render.fps_base
    if settings.length == 'SCENE':
        start, count = scene.frame_start, scene.frame_end - scene.frame_start + 1
    else:
        start, count = settings.start_frame, int(math.floor(settings.seconds * fps + 1e-9)) + 1
    if count < 2:
        raise BakeError("the bake needs at least two frames: lengthen it")
    if start + count - 1 > LAST_FRAME:
        raise BakeError(f"the bake would end at frame {start + count - 1}, past Blender's last "
                        f"frame {LAST_FRAME}: start it earlier or shorten it")
    return start, count, fps


def replay(creature, settings, depsgraph, random_seed=None) -> dict:
    """What the engine needs to run the creature on its chosen ground: its model, a controller
    (the stored best genome, or with `random_seed` a random network as `simulate --seed` makes),
    the terrain and the physics and control settings. Reads the scene, changes nothing."""
    try:
        model, warnings = model_from_object(creature)
    except MeshModelError as e:
        raise BakeError(str(e)) from None
    genome = stored_genome(creature, model) if random_seed is None else None
    engine = replay_for(model, genome, random_seed or 0)
    controller, warnings = engine.controller, engine.warnings + warnings
    physics, control, terrain_params = engine.physics, engine.control, engine.terrain_params
    try:
        physics.check()
        control.check()
    except ValueError as e:
        raise BakeError(f"{creature.name}'s stored settings: {e}") from None
    terrain = bake_terrain(settings, terrain_params, creature, model, depsgraph)
    warnings = warnings + settings_warnings(
        creature, terrain_params if settings.ground == 'SEED' else None, physics,
        "the engine's defaults, as `simulate --seed` uses" if random_seed is not None
        else "the settings its gait was evolved with")
    try:
        check_under(terrain, model)
    except TerrainError as e:
        raise BakeError(f"{creature.name}: {mesh_terms(str(e))}") from None
    return {"model": model, "warnings": warnings, "controller": controller,
            "terrain": terrain, "physics": physics, "control": control}


def simulate(creature, settings, scene, depsgraph) -> dict:
    """The bake's trajectory, frames (F, P, 2) in the creature's drawing plane."""
    run = replay(creature, settings, depsgraph)
    start, count, fps = bake_span(settings, scene)
    # One step more than the frames need, so rounding to whole steps never loses the last frame.
    seconds = (count - 1) / fps + run["physics"].dt
    trajectory = simulate_trajectory(run["model"], run["controller"], run["terrain"], seconds,
                                     fps, run["physics"], run["control"])
    frames = np.asarray(trajectory["frames"], dtype=np.float64)[:count]
    model, frames, terrain = in_scene_units(run["model"], frames, trajectory["terrain"])
    run.update(start=start, fps=fps, distance=trajectory["distance"], model=model, frames=frames,
               terrain_points=terrain)
    return run


def in_scene_units(model, frames, terrain_points):
    """The engine's model, frames (F, P·2) and terrain, in metres, as the model, frames
    (F, P, 2) and terrain (K, 2) in Blender units that bakes and previews are built of."""
    unit = metres_per_unit()
    frames = np.asarray(frames, dtype=np.float64)
    return (dataclasses.replace(model, points=model.points / unit),
            frames.reshape(len(frames), model.n_points, 2) / unit,
            np.asarray(terrain_points, dtype=np.float64) / unit)


# --- removing a previous bake ----------------------------------------------------------------

_KIND_OF = {'OBJECT': "objects", 'ARMATURE': "armatures", 'MESH': "meshes", 'CAMERA': "cameras",
            'LIGHT': "lights", 'ACTION': "actions", 'NODETREE': "node_groups",
            'MATERIAL': "materials"}
"""The bpy.data collection of each kind of datablock a bake creates, by ID.id_type."""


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
    found = [block for block in _blocks(created) if block is not None]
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


# --- keys ------------------------------------------------------------------------------------

def fcurves_for(owner, name: str):
    """A new action on `owner` and the collection its F-curves go in.

    Blender 4.2-4.3 keep F-curves on the action; 4.4 introduced slotted actions, where they live in
    a channelbag per slot on a keyframe strip, and 5.0 removed `action.fcurves`.
    """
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


_LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


def _tag(block, creature):
    block[BAKE_OF] = creature
    item = creature.creeper_bake.created.add()
    item.kind, item.block = _KIND_OF[block.id_type], block.name
    return block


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


def _xz(points_2d, y=0.0):
    """Model (x, y) to the creature's local (x, y, z): the drawing plane is local XZ."""
    out = np.full(points_2d.shape[:-1] + (3,), y, dtype=np.float64)
    out[..., 0], out[..., 2] = points_2d[..., 0], points_2d[..., 1]
    return out


# --- the rig ---------------------------------------------------------------------------------

def build_rig(creature, model, frames, start):
    """The armature, keyed on every frame (bind_rig binds the creature to it)."""
    names = bone_names(model)
    lines = model.lines
    data = _tag(bpy.data.armatures.new(f"{creature.name} Gait"), creature)
    data.display_type = 'STICK'
    rig = _link(_tag(bpy.data.objects.new(f"{creature.name} Gait", data), creature), creature)
    rig.show_in_front = True

    rest_points = _xz(model.points)
    # Bones are made in edit mode, which mode_set enters on the context's active object (and its
    # edit object, the view layer's active one): the rig's, whatever the caller's context holds
    # (a script's temp_override of the creature, say).
    bpy.context.view_layer.objects.active = rig
    with bpy.context.temp_override(active_object=rig, object=rig):
        bpy.ops.object.mode_set(mode='EDIT')
        try:
            for name, (i, j) in zip(names, lines.tolist()):
                bone = data.edit_bones.new(name)
                bone.head, bone.tail = rest_points[i], rest_points[j]
                bone.align_roll((0.0, -1.0, 0.0))
        finally:
            bpy.ops.object.mode_set(mode='OBJECT')

    rest = np.array([np.array(data.bones[name].matrix_local) for name in names])
    rotation, head_rest = rest[:, :3, :3], rest[:, :3, 3]
    head = _xz(frames[:, lines[:, 0]])
    direction = frames[:, lines[:, 1]] - frames[:, lines[:, 0]]
    drawn = model.points[lines[:, 1]] - model.points[lines[:, 0]]
    # A rotation by theta about +Y turns the XZ-plane angle atan2(z, x) by -theta.
    theta = np.unwrap(np.arctan2(drawn[:, 1], drawn[:, 0])
                      - np.arctan2(direction[..., 1], direction[..., 0]), axis=0)
    stretch = np.hypot(direction[..., 0], direction[..., 1]) / np.hypot(drawn[:, 0], drawn[:, 1])
    # Pose channels are in the bone's rest frame: location R^T (head - head_rest), and the
    # rotation axis +Y seen from the bone, which is R^T (0, 1, 0), row 1 of R.
    location = np.einsum("bji,fbj->fbi", rotation, head - head_rest)
    quaternion = np.empty(theta.shape + (4,))
    quaternion[..., 0] = np.cos(theta / 2)
    quaternion[..., 1:] = np.sin(theta / 2)[..., None] * rotation[:, 1, :]

    action, fcurves = fcurves_for(rig, f"{creature.name} Gait")
    _tag(action, creature)
    channels = []
    for b, name in enumerate(names):
        bone = f'pose.bones["{name}"]'
        channels += [(f"{bone}.location", k, location[:, b, k]) for k in range(3)]
        channels += [(f"{bone}.rotation_quaternion", k, quaternion[:, b, k]) for k in range(4)]
        channels.append((f"{bone}.scale", 1, stretch[:, b]))
    key_channels(fcurves, channels, start + np.arange(len(frames)))
    return rig


def bind_rig(creature, model, rig) -> None:
    """The creature deformed by the rig: each vertex follows, fully, the first bone it is an end
    of."""
    names, lines = bone_names(model), model.lines
    points, first = np.unique(lines.ravel(), return_index=True)
    owner = np.full(model.n_points, -1)
    owner[points] = first // 2
    for b, name in enumerate(names):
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


# --- ground, render body, camera, light ------------------------------------------------------

def creature_size(model) -> float:
    """The drawn figure's larger extent (of a model in Blender units, see in_scene_units; at
    least 10 cm), the unit everything around it is scaled by."""
    return max(float(np.ptp(model.points, axis=0).max()), 0.1 / metres_per_unit())


def build_ground(creature, terrain_points, x_range, size):
    """A solid-looking strip along the walked stretch of the terrain, in the creature's frame."""
    low, high = x_range
    inside = terrain_points[(terrain_points[:, 0] > low) & (terrain_points[:, 0] < high)]
    ends = np.column_stack([[low, high], np.interp([low, high], terrain_points[:, 0],
                                                   terrain_points[:, 1])])
    profile = np.vstack([ends[:1], inside, ends[1:]])
    k = len(profile)
    metre = 1.0 / metres_per_unit()
    half_depth, bottom = max(metre, size), profile[:, 1].min() - max(0.5 * metre, size)
    front = _xz(profile, -half_depth)
    back = _xz(profile, half_depth)
    base = front.copy()
    base[:, 2] = bottom
    vertices = np.vstack([front, back, base])
    a = np.arange(k - 1)
    top = np.column_stack([a, a + 1, k + a + 1, k + a])
    skirt = np.column_stack([2 * k + a, 2 * k + a + 1, a + 1, a])
    mesh = _tag(bpy.data.meshes.new(f"{creature.name} Ground"), creature)
    mesh.from_pydata(vertices.tolist(), [], np.vstack([top, skirt]).tolist())
    mesh.materials.append(_material(creature, "Ground", (0.30, 0.42, 0.22, 1.0)))
    return _link(_tag(bpy.data.objects.new(f"{creature.name} Ground", mesh), creature), creature)


def _material(creature, what, color):
    material = _tag(bpy.data.materials.new(f"{creature.name} {what}"), creature)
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
    tree = _tag(bpy.data.node_groups.new(f"{creature.name} Body", 'GeometryNodeTree'), creature)
    tree.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    tree.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    nodes, links = tree.nodes, tree.links
    stick = nodes.new("NodeGroupInput")
    muscle = nodes.new("GeometryNodeInputNamedAttribute")
    muscle.data_type = 'BOOLEAN'
    muscle.inputs["Name"].default_value = MUSCLE
    other = nodes.new("FunctionNodeBooleanMath")
    other.operation = 'NOT'
    links.new(muscle.outputs["Attribute"], other.inputs[0])
    circle = nodes.new("GeometryNodeCurvePrimitiveCircle")
    circle.inputs["Resolution"].default_value = 8
    circle.inputs["Radius"].default_value = radius
    join = nodes.new("GeometryNodeJoinGeometry")

    def paint_and_join(geometry, material):
        paint = nodes.new("GeometryNodeSetMaterial")
        paint.inputs["Material"].default_value = material
        links.new(geometry, paint.inputs["Geometry"])
        links.new(paint.outputs["Geometry"], join.inputs["Geometry"])

    red = _material(creature, "Muscle", (0.75, 0.06, 0.04, 1.0))
    body_color = _material(creature, "Body", (0.85, 0.55, 0.15, 1.0))
    # Muscles and the other lines as separate tubes: the selection is exact on edges, whereas an
    # edge attribute carried onto tube faces would bleed into the neighbours of every muscle.
    for selection, material in ((muscle.outputs["Attribute"], red), (other.outputs[0], body_color)):
        to_curve = nodes.new("GeometryNodeMeshToCurve")
        links.new(stick.outputs["Geometry"], to_curve.inputs["Mesh"])
        links.new(selection, to_curve.inputs["Selection"])
        tubes = nodes.new("GeometryNodeCurveToMesh")
        links.new(to_curve.outputs["Curve"], tubes.inputs["Curve"])
        links.new(circle.outputs["Curve"], tubes.inputs["Profile Curve"])
        paint_and_join(tubes.outputs["Mesh"], material)
    ball = nodes.new("GeometryNodeMeshUVSphere")
    ball.inputs["Segments"].default_value = 12
    ball.inputs["Rings"].default_value = 6
    ball.inputs["Radius"].default_value = 1.6 * radius
    joints = nodes.new("GeometryNodeInstanceOnPoints")
    links.new(stick.outputs["Geometry"], joints.inputs["Points"])
    links.new(ball.outputs["Mesh"], joints.inputs["Instance"])
    real = nodes.new("GeometryNodeRealizeInstances")
    links.new(joints.outputs["Instances"], real.inputs["Geometry"])
    paint_and_join(real.outputs["Geometry"], body_color)
    out = nodes.new("NodeGroupOutput")
    links.new(join.outputs["Geometry"], out.inputs["Geometry"])
    body = _link(_tag(bpy.data.objects.new(f"{creature.name} Body", creature.data), creature),
                 creature)
    body.modifiers.new(MODIFIER, 'ARMATURE').object = rig
    body.modifiers.new("Creeper Body", 'NODES').node_group = tree
    body.hide_select = True
    return body


def _moving_average(values, window):
    """Centred moving average along axis 0, the ends padded with their values."""
    if window < 2:
        return values
    pad = window // 2
    padded = np.concatenate([np.repeat(values[:1], pad, 0), values,
                             np.repeat(values[-1:], window - 1 - pad, 0)])
    cumulative = np.cumsum(np.concatenate([np.zeros_like(values[:1]), padded]), axis=0)
    return (cumulative[window:] - cumulative[:-window]) / window


def build_camera(context, creature, frames, fps, start, size):
    """A camera that follows the creature's smoothed centre from the front (local -Y), far
    enough back that every point stays in the picture on every frame, with a margin (bake()
    makes it the scene's)."""
    data = _tag(bpy.data.cameras.new(f"{creature.name} Camera"), creature)
    data.lens = 50.0
    centre = _moving_average(frames.mean(axis=1), max(1, int(round(CAMERA_SMOOTHING * fps))))
    reach = np.abs(frames - centre[:, None, :]).max(axis=(0, 1))
    render = context.scene.render
    aspect = (render.resolution_x * render.pixel_aspect_x) / (
        render.resolution_y * render.pixel_aspect_y)
    width = CAMERA_MARGIN * 2.0 * max(reach[0], reach[1] * aspect, 0.3 * size)
    # The sensor spans the picture's longer side (sensor fit AUTO).
    span = width if aspect >= 1.0 else width / aspect
    distance = 0.5 * span / math.tan(math.atan(0.5 * data.sensor_width / data.lens))
    data.clip_end = max(100.0, 10.0 * distance)
    camera = _link(_tag(bpy.data.objects.new(f"{creature.name} Camera", data), creature),
                   creature)
    # In the creature's space, as the camera is its child.
    path = _xz(centre)
    path[:, 1] -= distance * math.cos(CAMERA_PITCH)
    path[:, 2] += distance * math.sin(CAMERA_PITCH)
    camera.rotation_euler = Euler((math.pi / 2 - CAMERA_PITCH, 0.0, 0.0))
    if creature.matrix_world.is_negative:
        camera.scale.x = -1.0         # a mirrored parent would mirror the picture
    camera.location = Vector(path[0])
    action, fcurves = fcurves_for(camera, f"{creature.name} Camera")
    _tag(action, creature)
    key_channels(fcurves, [("location", k, path[:, k]) for k in range(3)],
                 start + np.arange(len(frames)))
    return camera


def build_light(creature, frames, size):
    """A sun from the camera's side and above, so the front of the figure is lit."""
    data = _tag(bpy.data.lights.new(f"{creature.name} Sun", 'SUN'), creature)
    data.energy = 3.0
    light = _link(_tag(bpy.data.objects.new(f"{creature.name} Sun", data), creature), creature)
    light.rotation_euler = Euler((math.radians(50.0), 0.0, math.radians(25.0)))
    light.location = Vector(_xz(frames[0].mean(axis=0)) + (0, 0, 3 * size))
    return light


def bake(context, creature, settings) -> dict:
    """Simulate and build the bake of `creature`, then replace its previous bake with it;
    raises BakeError before changing anything, and a bake that fails on the way leaves the
    previous one as it was."""
    previous = bake_ids(creature)
    if settings.ground == 'OBJECT' and settings.ground_object in previous:
        raise BakeError(f"ground object {settings.ground_object.name} is part of "
                        f"{creature.name}'s last bake, which baking again removes: duplicate it "
                        "(Shift+D) to keep it as a ground of your own")
    began = time.perf_counter()
    run = simulate(creature, settings, context.scene, context.evaluated_depsgraph_get())
    simulated = time.perf_counter()
    if context.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    view_layer, scene = context.view_layer, context.scene
    # By name: a selected object may be part of the bake about to be replaced. The view layer's
    # own selection, as edit mode on the new rig would take in every selected armature.
    selected, active = [obj.name for obj in view_layer.objects.selected], view_layer.objects.active
    for obj in list(view_layer.objects.selected):
        obj.select_set(False)
    listed = creature.creeper_bake.created
    kept = len(listed)
    # The previous bake steps out of the way of the names the new one is made with (Blender
    # would give those a ".001", and cut a long name to fit it), and takes them back if the new
    # one fails.
    names = [block.name for block in previous]
    for k, block in enumerate(previous):
        block.name = f"creeper-replaced-{k}"
    try:
        rig, camera = build(context, creature, settings, run)
    except BaseException:
        # Whatever went wrong, the previous bake stays: take away what this one made so far.
        bpy.data.batch_remove([b for b in _blocks(list(listed)[kept:]) if b is not None])
        forget_since(listed, kept)
        for block, name in zip(previous, names):
            block.name = name
        _reselect(view_layer, selected, active)
        raise
    built = _blocks(list(listed)[kept:])

    remove_bake(creature, scene, previous)
    listed.clear()
    settings.baked_for = creature.name
    for block in built:
        item = listed.add()
        item.kind, item.block = _KIND_OF[block.id_type], block.name
    bind_rig(creature, run["model"], rig)
    if camera is not None:
        settings.replaced_camera = scene.camera.name if scene.camera is not None else ""
        scene.camera = camera
    start, count = run["start"], len(run["frames"])
    scene.frame_start, scene.frame_end = start, start + count - 1
    scene.frame_set(start)
    _reselect(view_layer, selected + [creature.name], creature)
    run["seconds"] = {"simulate": simulated - began, "build": time.perf_counter() - simulated}
    return run


def build(context, creature, settings, run):
    """Every object of the bake, beside the creature's previous bake: (rig, camera or None)."""
    model, frames, start, fps = run["model"], run["frames"], run["start"], run["fps"]
    size = creature_size(model)
    rig = build_rig(creature, model, frames, start)
    if settings.ground != 'OBJECT':
        reach = (3.0 if settings.camera else 1.0) * size
        build_ground(creature, run["terrain_points"],
                     (frames[..., 0].min() - reach, frames[..., 0].max() + reach), size)
    build_body(creature, rig, 0.02 * size)
    camera = build_camera(context, creature, frames, fps, start, size) if settings.camera else None
    if settings.light:
        build_light(creature, frames, size)
    return rig, camera


def forget_since(listed, kept: int) -> None:
    """Drop the items a bake list got after its first `kept`."""
    while len(listed) > kept:
        listed.remove(kept)


def _blocks(items):
    """The datablocks of this file that bake-list items name."""
    return [getattr(bpy.data, item.kind).get((item.block, None)) for item in items]


def _reselect(view_layer, names, active):
    """Select the objects named (those still there) and make `active` the active one."""
    for name in names:
        if name in view_layer.objects:
            view_layer.objects[name].select_set(True)
    view_layer.objects.active = active


def creature_poll(cls, context, select_message: str = "Select the creature's mesh",
                  previewing_message: str = "Stop the creature's preview first (Esc)",
                  object_mode: bool = False, local: bool = True) -> bool:
    """Poll of the operators that run a creature: its mesh is active (in Object Mode if asked),
    not previewing nor sharing its mesh with a creature that is, and (if asked) local;
    otherwise say which, through the operator's poll message."""
    obj = context.active_object
    if obj is None or obj.type != 'MESH' or (object_mode and context.mode != 'OBJECT'):
        cls.poll_message_set(select_message)
        return False
    if obj.session_uid in previews:
        cls.poll_message_set(previewing_message)
        return False
    previewing = _previewing(obj.data)
    if previewing is not None:
        # A linked duplicate (Alt+D) shows the preview's simulated frame as much as its creature.
        cls.poll_message_set(f"{obj.name} shares its mesh with {previewing.name}, which is "
                             "previewing: stop its preview first (Esc)")
        return False
    library = _library_of(obj) if local else None
    if library is not None:
        # A linked creature's run and bake could not be saved with this file.
        cls.poll_message_set(f"{obj.name} comes from {library.filepath}: make it local first "
                             "(Object > Relations > Make Local > Selected Objects and Data)")
        return False
    return True


def _previewing(mesh):
    """The creature previewing on `mesh`, or None."""
    return next((session.creature for session in previews.values() if session.mesh == mesh),
                None)


def _library_of(obj):
    """The library a linked or overridden object (or its mesh) comes from, None if local."""
    if obj.override_library is not None and obj.override_library.reference is not None:
        return obj.override_library.reference.library
    return obj.library or obj.data.library


class CREEPER_OT_bake(bpy.types.Operator):
    """Simulate the creature's best gait and bake it as keyframed armature animation"""

    bl_idname = "creeper.bake"
    bl_label = "Bake Gait"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return creature_poll(cls, context)

    def execute(self, context):
        creature = context.active_object
        try:
            run = bake(context, creature, creature.creeper_bake)
        except BakeError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        for warning in run["warnings"]:
            self.report({'WARNING'}, warning)
        count = len(run["frames"])
        self.report({'INFO'}, (
            f"Baked {creature.name}: frames {run['start']}-{run['start'] + count - 1}, "
            f"{run['distance']:.2f} m forward (simulated in {run['seconds']['simulate']:.1f} s, "
            f"built in {run['seconds']['build']:.2f} s)"))
        return {'FINISHED'}


CLASSES = (CREEPER_OT_bake,)

"""creeper.bake in real Blender: the baked animation is the engine's own trajectory.

A short evolution by the engine's command line gives a real genome; the creature carries it the way
creeper.evolve leaves it (`Object.creeper.best_genome`). Every check compares Blender's evaluated,
deformed mesh with `python -m creeper_addon simulate` for the same genome, ground and frame rate.
"""

import json
import math
import os
import re
import subprocess
import sys
import textwrap

import bpy
import numpy as np
import pytest
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Matrix, Vector

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIPED = os.path.join(ROOT, "tests", "cycle_creatures", "flatfoot-biped.txt")
"""The flat-footed biped (bundled until 2026-12-20): the figures and points these tests name are
its own."""
FPS = 24
TOLERANCE = 1e-4


def engine(*args, cwd=ROOT):
    result = subprocess.run([sys.executable, "-m", "creeper_addon", *args], cwd=cwd,
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return result


@pytest.fixture(scope="session")
def best_json(tmp_path_factory):
    """A genome from a short real evolution of the bundled biped, over the 8 s the tests bake
    (its champions walk 0.8-1.5 m in them, seeds 1-7)."""
    out = tmp_path_factory.mktemp("evolved")
    engine("evolve", BIPED, "--out", str(out), "--population", "20", "--generations", "8",
           "--seconds", "8", "--seed", "5", "--workers", "1")
    return out / "best.json"


def engine_frames(tmp_path, genome, seconds, terrain="flat", seed=0, fps=FPS):
    """(F, P, 2) positions from the engine's simulate, and its terrain."""
    out = tmp_path / f"traj-{terrain.replace(os.sep, '_')}-{seed}.json"
    args = ["simulate", BIPED, "--seconds", repr(seconds), "--fps", str(fps), "--terrain",
            terrain, "--seed", str(seed), "--out", str(out)]
    engine(*args, *(["--genome", str(genome)] if genome else []))
    traj = json.loads(out.read_text())
    frames = np.array(traj["frames"])
    return frames.reshape(len(frames), -1, 2), np.array(traj["terrain"])


def add_biped(best_json=None, name=None):
    assert bpy.ops.import_scene.creeper_model(filepath=BIPED) == {'FINISHED'}
    creature = bpy.context.active_object
    if name:
        creature.name = name
    if best_json is not None:
        creature.creeper.best_genome = best_json.read_text()
    # The muscle view adds tubes to the evaluated mesh; off, every evaluated vertex is a point.
    creature.modifiers["Creeper Muscles"].show_viewport = False
    bpy.context.scene.render.fps, bpy.context.scene.render.fps_base = FPS, 1.0
    return creature


def evaluated_world(obj):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    evaluated.to_mesh_clear()
    world = np.array(obj.matrix_world)
    return co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]


def expected_world(obj, frames_2d):
    local = np.zeros(frames_2d.shape[:-1] + (3,))
    local[..., 0], local[..., 2] = frames_2d[..., 0], frames_2d[..., 1]
    world = np.array(obj.matrix_world)
    return local @ world[:3, :3].T + world[:3, 3]


def baked_objects(creature):
    return sorted(o.name for o in bpy.data.objects if o.get("creeper_bake_of") == creature)


def rig_of(creature):
    return next(o for o in bpy.data.objects
                if o.get("creeper_bake_of") == creature and o.type == 'ARMATURE')


def fcurves(obj):
    """The F-curves animating `obj`, through whichever action API this Blender has."""
    animation = obj.animation_data
    if bpy.app.version < (4, 4, 0):
        return list(animation.action.fcurves)
    from bpy_extras.anim_utils import action_get_channelbag_for_slot
    return list(action_get_channelbag_for_slot(animation.action, animation.action_slot).fcurves)


def bake(creature, **settings):
    for name, value in settings.items():
        setattr(creature.creeper_bake, name, value)
    assert bpy.ops.creeper.bake() == {'FINISHED'}


def scene_state(creature):
    """What a refused bake must leave exactly as it was."""
    kinds = ("objects", "armatures", "actions", "meshes", "cameras", "lights", "node_groups",
             "materials")
    co = np.empty(len(creature.data.vertices) * 3)
    creature.data.vertices.foreach_get("co", co)
    scene = bpy.context.scene
    return ({k: sorted(getattr(bpy.data, k).keys()) for k in kinds},
            [m.name for m in creature.modifiers], [g.name for g in creature.vertex_groups],
            co.tolist(), (scene.frame_start, scene.frame_end, scene.camera))


# --- the animation is the engine's trajectory ------------------------------------------------

def test_every_evaluated_vertex_follows_the_engines_trajectory(best_json, tmp_path):
    creature = add_biped(best_json)
    creature.matrix_world = Matrix.LocRotScale((1.5, -0.7, 0.3),
                                               Matrix.Rotation(math.radians(30), 3, 'Z'), None)
    seconds, start = 6.0, 5
    bake(creature, seconds=seconds, start_frame=start, ground='SEED', terrain_seed=7)
    expected, terrain = engine_frames(tmp_path, best_json, seconds, "rough", seed=7)
    assert len(expected) == seconds * FPS + 1

    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (start, start + len(expected) - 1)
    assert np.ptp(expected[..., 0]) > 0.05, "the evolved creature should move"
    worst = 0.0
    for k, positions in enumerate(expected):
        scene.frame_set(start + k)
        got = evaluated_world(creature)
        assert got.shape == (len(creature.data.vertices), 3) == positions.shape[:1] + (3,)
        worst = max(worst, float(np.abs(got - expected_world(creature, positions)).max()))
    assert worst < TOLERANCE

    # The ground it walked on: its top follows the engine's terrain polyline.
    ground = next(o for o in bpy.data.objects if o.name == f"{creature.name} Ground")
    top = np.array([v.co for v in ground.data.vertices])
    top = top[np.abs(top[:, 2] - np.interp(top[:, 0], terrain[:, 0], terrain[:, 1])) < 1e-5]
    assert np.ptp(top[:, 0]) > np.ptp(expected[..., 0])


@pytest.mark.parametrize("fps, fps_base", [(25, 1.0), (30, 1.001)])
def test_a_bake_at_another_frame_rate_follows_the_engine_at_that_rate(best_json, tmp_path, fps,
                                                                      fps_base):
    """At 25 or 29.97 fps frames fall between the engine's steps (1/180 s), unlike at 24."""
    creature = add_biped(best_json)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = fps, fps_base
    bake(creature, seconds=2.0, ground='FLAT')
    expected, _ = engine_frames(tmp_path, best_json, 2.0, fps=repr(fps / fps_base))
    assert scene.frame_end - scene.frame_start + 1 == len(expected)
    worst = 0.0
    for k, positions in enumerate(expected):
        scene.frame_set(scene.frame_start + k)
        worst = max(worst, float(np.abs(evaluated_world(creature)
                                        - expected_world(creature, positions)).max()))
    assert worst < TOLERANCE


def test_a_bake_rides_along_with_a_moving_creature(best_json, tmp_path):
    """A creature carried by a keyed parent (a cart): at every frame its mesh and render body
    are the engine's trajectory under its transform of that frame, on its own ground."""
    cart = bpy.data.objects.new("cart", None)
    bpy.context.collection.objects.link(cart)
    for frame, x in ((1, 0.0), (2 * FPS + 1, 5.0)):
        cart.location.x = x
        cart.keyframe_insert("location", index=0, frame=frame)
    creature = add_biped(best_json)
    creature.parent = cart
    bpy.context.scene.frame_set(FPS)              # baked from the middle of the move
    bake(creature, seconds=2.0, ground='SEED', terrain_seed=7)
    expected, _ = engine_frames(tmp_path, best_json, 2.0, "rough", seed=7)
    body = bpy.data.objects["biped Body"]
    ground = bpy.data.objects["biped Ground"]
    for k in (0, FPS, 2 * FPS):
        bpy.context.scene.frame_set(1 + k)
        assert creature.matrix_world.translation.x == pytest.approx(5.0 * k / (2 * FPS))
        want = expected_world(creature, expected[k])
        assert np.abs(evaluated_world(creature) - want).max() < TOLERANCE
        assert ground.matrix_world == creature.matrix_world == body.matrix_world


def test_a_mirrored_creature_is_filmed_unmirrored(best_json):
    creature = add_biped(best_json)
    creature.scale.x = -1.0
    bake(creature, seconds=2.0, ground='FLAT', camera=True)
    camera = bpy.context.scene.camera
    assert camera.parent == creature and not camera.matrix_world.is_negative


def test_a_creature_also_in_an_excluded_collection_bakes_into_the_visible_one(best_json):
    creature = add_biped(best_json)
    for name in ("Hidden", "Shown"):
        collection = bpy.data.collections.new(name)
        bpy.context.scene.collection.children.link(collection)
        collection.objects.link(creature)
    bpy.context.view_layer.layer_collection.children["Hidden"].exclude = True
    bake(creature, seconds=2.0, ground='FLAT')
    assert [c.name for c in bpy.data.objects["biped Gait"].users_collection] != ["Hidden"]
    assert "biped Gait" in bpy.context.view_layer.objects


def test_a_bake_in_a_scene_in_centimetres_walks_in_metres(best_json, tmp_path, ext):
    """Added in a scene whose unit is a centimetre, the biped is 45 units tall; the engine
    simulates it 0.45 m tall, and the bake shows that in the scene's units."""
    units = bpy.context.scene.unit_settings
    units.system, units.scale_length = 'METRIC', 0.01
    creature = add_biped(best_json)
    assert np.ptp([v.co.z for v in creature.data.vertices]) == pytest.approx(45.0)
    bake(creature, seconds=2.0, ground='FLAT')
    model_file = tmp_path / "as_read.txt"
    assert bpy.ops.export_scene.creeper_model(filepath=str(model_file)) == {'FINISHED'}
    # Read back in metres exactly as the file has them, so that the genome fits the creature.
    read_model = ext("creeper_addon.model").read_model
    assert np.array_equal(read_model(model_file)[0].points, read_model(BIPED)[0].points)
    traj = tmp_path / "traj.json"
    engine("simulate", str(model_file), "--genome", str(best_json), "--seconds", "2", "--fps",
           str(FPS), "--terrain", "flat", "--out", str(traj))
    frames = np.array(json.loads(traj.read_text())["frames"])
    expected = frames.reshape(len(frames), -1, 2) / 0.01
    assert np.ptp(frames[:, 0::2]) > 0.01, "it should move"
    for k in (0, FPS, 2 * FPS):
        bpy.context.scene.frame_set(1 + k)
        want = expected_world(creature, expected[k])
        assert np.abs(evaluated_world(creature) - want).max() < TOLERANCE / 0.01
    assert bpy.ops.creeper.preview(frames=3) == {'FINISHED'}


def test_a_creature_in_two_scenes_bakes_into_the_scene_at_hand(best_json):
    creature = add_biped(best_json)
    herd = bpy.data.collections.new("Herd")          # a collection of this scene only
    bpy.context.scene.collection.children.link(herd)
    for collection in creature.users_collection:
        collection.objects.unlink(creature)
    herd.objects.link(creature)
    other = bpy.data.scenes.new("Other")
    other.collection.objects.link(creature)
    bpy.context.window.scene = other
    bpy.context.view_layer.objects.active = creature
    bake(creature, seconds=2.0, ground='FLAT')
    assert {o.name for o in other.objects} >= {"biped Gait", "biped Ground", "biped Body"}
    assert other.camera.name == "biped Camera"


def test_one_bone_per_line_keyed_on_every_frame(best_json):
    creature = add_biped(best_json)
    bake(creature, seconds=2.0, start_frame=11, ground='FLAT')
    rig = rig_of(creature)
    model_lines = [tuple(e.vertices) for e in creature.data.edges]
    assert [b.name for b in rig.data.bones] == [f"p{i}-p{j}" for i, j in model_lines]
    curves = fcurves(rig)
    assert {c.data_path.split('"')[1] for c in curves} == {b.name for b in rig.data.bones}
    for curve in curves:
        keys = np.empty(len(curve.keyframe_points) * 2)
        curve.keyframe_points.foreach_get("co", keys)
        assert keys[0::2].tolist() == list(range(11, 11 + 2 * FPS + 1))
        # Linear between frames: motion blur and a retimed playback show no Bezier overshoot.
        assert {key.interpolation for key in curve.keyframe_points} == {'LINEAR'}
    modifier = creature.modifiers[0]
    assert modifier.type == 'ARMATURE' and modifier.object == rig
    assert {g.name for g in creature.vertex_groups} <= {b.name for b in rig.data.bones}


def test_bake_of_the_scene_frame_range(best_json, tmp_path):
    creature = add_biped(best_json)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 10, 58
    bake(creature, length='SCENE', ground='FLAT')
    assert (scene.frame_start, scene.frame_end) == (10, 58)
    for curve in fcurves(rig_of(creature)):
        assert (len(curve.keyframe_points), *curve.range()) == (49, 10, 58)
    expected, _ = engine_frames(tmp_path, best_json, 48 / FPS)
    for frame in (10, 33, 58):
        scene.frame_set(frame)
        assert np.abs(evaluated_world(creature)
                      - expected_world(creature, expected[frame - 10])).max() < TOLERANCE


def profile_object(kind, xs, heights, make_mesh):
    """A mesh strip across the creature's drawing plane (with a lower strip beneath, which its
    top must hide, and a higher one behind, which does not cross the plane) or a poly curve in
    that plane, whose top along X is the profile (xs, heights)."""
    if kind == "mesh":
        n = len(xs)
        vertices = []
        for lift, depths in ((0.0, (-1.0, 1.0)), (-3.0, (-1.0, 1.0)), (2.0, (1.5, 4.0))):
            vertices += [(x, y, z + lift) for y in depths for x, z in zip(xs, heights)]
        faces = [(s + k, s + k + 1, s + n + k + 1, s + n + k)
                 for s in range(0, 6 * n, 2 * n) for k in range(n - 1)]
        return make_mesh("hills", vertices, faces=faces)
    curve = bpy.data.curves.new("hills", 'CURVE')
    curve.dimensions = '3D'
    spline = curve.splines.new('POLY')
    spline.points.add(len(xs) - 1)
    for point, x, z in zip(spline.points, xs, heights):
        point.co = (x, 0.0, z, 1.0)
    obj = bpy.data.objects.new("hills", curve)
    bpy.context.collection.objects.link(obj)
    return obj


@pytest.mark.parametrize("kind", ["mesh", "curve"])
def test_ground_from_an_objects_top_surface(best_json, tmp_path, make_mesh, kind):
    """The engine walks on the same profile given as a terrain file."""
    xs = np.arange(-4.0, 12.5, 0.5)
    heights = np.round(0.12 * np.sin(xs) * 64) / 64 - 0.25 * (xs > 5)
    ground = profile_object(kind, xs, heights, make_mesh)
    profile = tmp_path / "profile.json"
    profile.write_text(json.dumps({"points": np.column_stack([xs, heights]).tolist()}))

    creature = add_biped(best_json)
    others = set(bpy.data.objects.keys())
    bake(creature, seconds=4.0, ground='OBJECT', ground_object=ground)
    expected, _ = engine_frames(tmp_path, best_json, 4.0, str(profile))
    for k in range(0, len(expected), 7):
        bpy.context.scene.frame_set(1 + k)
        assert np.abs(evaluated_world(creature) - expected_world(creature, expected[k])).max() \
            < TOLERANCE
    # The ground object is the ground: no second ground mesh.
    assert not any(name.endswith("Ground") for name in set(bpy.data.objects.keys()) - others)


def test_a_tilted_ground_is_walked_where_it_crosses_the_drawing_plane(best_json, tmp_path):
    """A grid tilted across the walking direction rises 2.6 m behind the creature: it walks on
    the grid where its drawing plane cuts it, the line z = 0."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=40, y_subdivisions=40, size=20)
    ground = bpy.context.active_object
    ground.rotation_euler.x = math.radians(15)
    creature = add_biped(best_json)
    bake(creature, seconds=2.0, ground='OBJECT', ground_object=ground)
    profile = tmp_path / "level.json"
    profile.write_text(json.dumps({"points": [[-10.0, 0.0], [10.0, 0.0]]}))
    expected, _ = engine_frames(tmp_path, best_json, 2.0, str(profile))
    for k in (0, FPS, 2 * FPS):
        bpy.context.scene.frame_set(1 + k)
        assert np.abs(evaluated_world(creature) - expected_world(creature, expected[k])).max() \
            < TOLERANCE


def test_where_surfaces_cross_the_drawing_plane_the_highest_is_the_ground(make_mesh, ext):
    """Two slopes crossing each other (a V), a high plate behind the plane, and a step."""
    creature = add_biped()
    ground = make_mesh("vee", [(x, y, 0.1 * x * sign) for sign in (-1, 1) for y in (-1, 1)
                               for x in (-5, 5)] + [(x, y, 9.0) for y in (2, 3) for x in (-5, 5)],
                       faces=[(0, 1, 3, 2), (4, 5, 7, 6), (8, 9, 11, 10)])
    depsgraph = bpy.context.evaluated_depsgraph_get()
    terrain = ext("operators.bake").ground_profile(ground, creature, depsgraph)
    x = np.linspace(-5, 5, 41)
    assert np.abs(terrain.height_at(x) - 0.1 * np.abs(x)).max() < 1e-6

    steps = make_mesh("steps", [(x, y, z) for x, z in ((-5, 0.2), (0, 0.2), (0, 0), (5, 0))
                                for y in (-1, 1)], faces=[(0, 1, 3, 2), (4, 5, 7, 6)])
    terrain = ext("operators.bake").ground_profile(steps, creature, depsgraph)
    assert terrain.height_at([-5, -0.01, 0.01, 5]) == pytest.approx([0.2, 0.2, 0, 0], abs=1e-6)


def test_a_ground_the_drawing_plane_cuts_along_a_faces_diagonal_is_found(make_mesh, ext):
    """A quad with two corners in the plane is two triangles that each only touch it, along a
    diagonal that is no edge of the mesh (a grid turned 45° about Z, say)."""
    creature = add_biped()
    diamond = make_mesh("diamond", [(-3, 0, 0.5), (0, -1, 0.5), (3, 0, 0.5), (0, 1, 0.5)],
                        faces=[(0, 1, 2, 3)])
    terrain = ext("operators.bake").ground_profile(diamond, creature,
                                                   bpy.context.evaluated_depsgraph_get())
    np.testing.assert_allclose(terrain.points, [[-3, 0.5], [3, 0.5]], atol=1e-6)


def test_follow_camera_keeps_the_creature_in_frame(best_json):
    creature = add_biped(best_json)
    bake(creature, seconds=8.0, ground='SEED', camera=True, light=True)
    scene = bpy.context.scene
    camera = scene.camera
    assert camera is not None and camera.get("creeper_bake_of") == creature
    assert any(o.type == 'LIGHT' and o.get("creeper_bake_of") == creature
               for o in bpy.data.objects)
    for frame in range(scene.frame_start, scene.frame_end + 1, 6):
        scene.frame_set(frame)
        for co in evaluated_world(creature):
            u, v, depth = world_to_camera_view(scene, camera, Vector(co))
            assert depth > 0 and 0.02 < u < 0.98 and 0.02 < v < 0.98


def test_save_and_reload_in_a_fresh_blender_gives_the_same_animation(best_json, tmp_path):
    creature = add_biped(best_json)
    bake(creature, seconds=3.0, ground='SEED', terrain_seed=2)
    frames = [1, 17, 40, 73]
    here = []
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        here.append(evaluated_world(creature).tolist())
    path = tmp_path / "baked.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))

    script = textwrap.dedent(f"""
        import json, sys
        import bpy, numpy as np
        bpy.ops.wm.open_mainfile(filepath={str(path)!r})
        obj = bpy.data.objects[{creature.name!r}]
        scene = bpy.context.scene
        out = {{"range": [scene.frame_start, scene.frame_end], "frames": []}}
        for frame in {frames!r}:
            scene.frame_set(frame)
            ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
            mesh = ev.to_mesh()
            co = np.empty(len(mesh.vertices) * 3)
            mesh.vertices.foreach_get("co", co)
            ev.to_mesh_clear()
            world = np.array(obj.matrix_world)
            out["frames"].append((co.reshape(-1, 3) @ world[:3, :3].T + world[:3, 3]).tolist())
        json.dump(out, sys.stdout)
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    there = json.loads(result.stdout[result.stdout.index("{"):])
    assert there["range"] == [1, 73]
    assert np.array_equal(np.array(there["frames"]), np.array(here))


def test_rebake_replaces_that_creatures_bake_and_nothing_else(best_json):
    first = add_biped(best_json, name="first")
    second = add_biped(best_json, name="second")
    second.location.y = 4.0
    bake(second, seconds=2.0, ground='FLAT')
    theirs = baked_objects(second)
    bpy.context.view_layer.objects.active = first
    bake(first, seconds=2.0, ground='SEED')
    mine = baked_objects(first)
    counts = {k: len(getattr(bpy.data, k)) for k in ("objects", "actions", "armatures", "meshes")}
    groups = [g.name for g in first.vertex_groups]

    rig_of(first).select_set(True)  # selected parts of the old bake are replaced all the same
    bake(first, seconds=3.0, ground='FLAT')
    assert baked_objects(first) == mine
    assert baked_objects(second) == theirs
    assert {k: len(getattr(bpy.data, k)) for k in counts} == counts
    assert [g.name for g in first.vertex_groups] == groups
    assert [m.type for m in first.modifiers].count('ARMATURE') == 1
    assert bpy.context.scene.frame_end == 3 * FPS + 1
    # The other creature still plays its own bake.
    assert rig_of(second).animation_data.action is not None
    assert second.modifiers[0].object == rig_of(second)


def test_rebake_after_a_line_is_redrawn_leaves_no_vertex_group_of_the_old_bones(best_json):
    creature = add_biped(best_json)
    bake(creature, seconds=1.0, ground='FLAT')
    assert "p1-p2" in creature.vertex_groups
    creature.data.edges[1].vertices = (2, 5)    # chest-tail redrawn as tail-heel: same counts
    bake(creature, seconds=1.0, ground='FLAT')
    bones = {b.name for b in rig_of(creature).data.bones}
    assert "p2-p5" in bones and "p1-p2" not in bones
    assert {g.name for g in creature.vertex_groups} <= bones


def _duplicate(obj):
    bpy.ops.object.select_all(action='DESELECT')
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.duplicate()
    return bpy.context.active_object


def test_rebake_keeps_copies_the_user_made_of_baked_objects(best_json):
    """Shift+D copies the BAKE_OF property too: a copy of the ground, or of the whole creature
    and its bake, is the user's and stays."""
    creature = add_biped(best_json)
    bake(creature, seconds=2.0, ground='SEED')
    ground = _duplicate(bpy.data.objects["biped Ground"])
    ground.name = "My Ground"
    twin = _duplicate(creature)
    twin.location.y = 3.0
    bake(twin, seconds=2.0, ground='FLAT')
    mine = baked_objects(creature)

    bpy.context.view_layer.objects.active = creature
    bake(creature, seconds=3.0, ground='SEED')
    assert "My Ground" in bpy.data.objects
    assert baked_objects(creature) == mine
    assert rig_of(creature).animation_data.action is not None
    assert [m.object for m in twin.modifiers if m.type == 'ARMATURE'] == [rig_of(twin)]


def test_rebake_keeps_copies_the_user_made_after_the_bakes_own_objects_are_gone(best_json):
    """The user keeps copies of the camera and sun, deletes the bake, and the orphaned data goes
    (as at a reload): the next bake has nothing of its own to replace and takes nothing of theirs."""
    creature = add_biped(best_json)
    bake(creature, seconds=1.0, ground='FLAT')
    for kind in ("Camera", "Sun"):
        _duplicate(bpy.data.objects[f"biped {kind}"]).name = f"My {kind}"
    bpy.data.batch_remove([o for o in bpy.data.objects if o.name.startswith("biped ")])
    bpy.data.orphans_purge(do_recursive=True)
    bpy.context.view_layer.objects.active = creature
    bake(creature, seconds=1.0, ground='FLAT')
    assert {"My Camera", "My Sun"} <= set(bpy.data.objects.keys())


def test_a_creature_with_a_long_name_bakes_the_same_names_every_time(best_json):
    """Blender cuts names at 63 bytes: a bake beside the previous one must not lose its names'
    ends to the suffix it got meanwhile."""
    creature = add_biped(best_json, name="d" * 61)
    bake(creature, seconds=1.0, ground='FLAT')
    first = baked_objects(creature)
    bake(creature, seconds=1.0, ground='FLAT')
    assert baked_objects(creature) == first


def test_a_script_bakes_through_a_context_override(best_json, tmp_path):
    """A farm script hands the operator its creature by temp_override, with another object
    active: the bake replaces the previous one and plays the engine's trajectory."""
    creature = add_biped(best_json)
    bake(creature, seconds=2.0, ground='FLAT')
    mine = baked_objects(creature)
    bpy.ops.object.armature_add()                   # active and selected in the view layer
    with bpy.context.temp_override(active_object=creature, object=creature,
                                   selected_objects=[creature]):
        assert bpy.ops.creeper.bake() == {'FINISHED'}
    assert baked_objects(creature) == mine
    assert len(rig_of(creature).data.bones) == len(creature.data.edges)
    expected, _ = engine_frames(tmp_path, best_json, 2.0)
    bpy.context.scene.frame_set(2 * FPS + 1)
    assert np.abs(evaluated_world(creature) - expected_world(creature, expected[-1])).max() \
        < TOLERANCE


def test_a_bake_that_fails_on_the_way_leaves_the_previous_bake(best_json, ext, monkeypatch):
    creature = add_biped(best_json)
    bake(creature, seconds=2.0, ground='SEED', camera=True, light=True)
    mine = baked_objects(creature)
    before = scene_state(creature)

    def broken(*args):
        raise RuntimeError("out of luck")
    monkeypatch.setattr(ext("operators.bake_build"), "build_light", broken)
    with pytest.raises(RuntimeError, match="out of luck"):
        bpy.ops.creeper.bake()
    assert scene_state(creature) == before
    assert creature.modifiers[0].object == rig_of(creature)
    monkeypatch.undo()
    bake(creature, seconds=3.0)                     # and the next bake replaces it whole
    assert baked_objects(creature) == mine
    assert bpy.context.scene.frame_end == 3 * FPS + 1


@pytest.mark.parametrize("how", ["full copy", "duplicate"])
def test_rebaking_a_copy_made_with_its_bake_replaces_the_copys_bake_only(best_json, how):
    """Scene > New > Full Copy, or Shift+D of the creature and its bake's objects: the copy's
    list names its original's blocks, while the copied bake says it is the copy's."""
    creature = add_biped(best_json)
    bake(creature, seconds=2.0, ground='SEED', camera=True, light=True)
    mine = baked_objects(creature)
    if how == "full copy":
        bpy.ops.scene.new(type='FULL_COPY')
        copy = bpy.context.scene.objects["biped.001"]
    else:
        for name in mine:
            bpy.data.objects[name].select_set(True)
        bpy.ops.object.duplicate()               # the body cannot be selected: it stays out
        copy = bpy.data.objects["biped.001"]
        copy.location.y = 3.0
    copied = set(bpy.data.objects.keys()) - {creature.name, *mine}
    assert copy.name in copied and len(copied) > 3
    bpy.context.view_layer.objects.active = copy
    bake(copy, seconds=3.0, ground='SEED', camera=True, light=True)
    theirs = baked_objects(copy)
    assert theirs == [f"biped.001 {what}" for what in ("Body", "Camera", "Gait", "Ground", "Sun")]
    # Nothing of the copied bake is left, and nothing of the original's bake went.
    assert set(bpy.data.objects.keys()) == {creature.name, *mine, copy.name, *theirs}
    assert baked_objects(creature) == mine
    assert [m.object for m in creature.modifiers if m.type == 'ARMATURE'] == [rig_of(creature)]
    assert [m.object for m in copy.modifiers if m.type == 'ARMATURE'] == [rig_of(copy)]
    assert bpy.context.scene.camera == bpy.data.objects["biped.001 Camera"]


def test_a_copy_rebakes_its_own_bake_after_its_original_was_renamed_and_rebaked(best_json):
    """Then no block the copy's list names is left: it is still a copy's list, not a list of
    the copy's own bake that the user deleted."""
    creature = add_biped(best_json)
    bake(creature, seconds=1.0, ground='FLAT', camera=True, light=True)
    for name in baked_objects(creature):
        bpy.data.objects[name].select_set(True)
    bpy.ops.object.duplicate()
    copy = bpy.data.objects["biped.001"]
    creature.name = "walker"
    bpy.context.view_layer.objects.active = creature
    bake(creature, seconds=1.0, ground='FLAT', camera=True, light=True)
    bpy.context.view_layer.objects.active = copy
    bake(copy, seconds=1.0, ground='FLAT', camera=True, light=True)
    theirs = [f"biped.001 {what}" for what in ("Body", "Camera", "Gait", "Ground", "Sun")]
    assert sorted(o.name for o in bpy.data.objects if o.parent == copy) == theirs
    assert baked_objects(copy) == theirs


def test_a_bake_from_a_file_older_than_the_bake_list_is_still_replaced(best_json):
    creature = add_biped(best_json)
    bake(creature, seconds=2.0, ground='SEED')
    mine = baked_objects(creature)
    creature.creeper_bake.created.clear()      # as such a file has it
    bake(creature, seconds=2.0, ground='SEED')
    assert baked_objects(creature) == mine
    assert len(creature.creeper_bake.created) > 0


def test_appending_a_baked_creature_brings_its_rig_not_its_whole_bake(best_json, tmp_path):
    creature = add_biped(best_json)
    bake(creature, seconds=2.0, ground='SEED', camera=True, light=True)
    path = str(tmp_path / "baked.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(app_template="", use_empty=True)
    bpy.ops.wm.append(filepath=f"{path}/Object/biped", directory=f"{path}/Object/",
                      filename="biped")
    assert sorted(bpy.data.objects.keys()) == ["biped", "biped Gait"]


@pytest.mark.parametrize("how", ["link", "override"])
def test_a_creature_from_a_library_is_refused_until_made_local(best_json, tmp_path, how):
    """Its evolution and bake could not be saved with the file that links it."""
    add_biped(best_json)
    library = str(tmp_path / "creatures.blend")
    bpy.ops.wm.save_as_mainfile(filepath=library)
    bpy.ops.wm.read_homefile(app_template="", use_empty=True)
    with bpy.data.libraries.load(library, link=True) as (source, target):
        target.objects = ["biped"]
    creature = target.objects[0]
    bpy.context.scene.collection.objects.link(creature)
    if how == "override":
        creature = creature.override_create(remap_local_usages=True)
    bpy.context.view_layer.objects.active = creature
    for operator in (bpy.ops.creeper.evolve, bpy.ops.creeper.bake, bpy.ops.creeper.preview):
        with pytest.raises(RuntimeError, match=r"biped comes from .*creatures\.blend: make it "
                                               r"local first \(Object > Relations > Make Local "
                                               r"> Selected Objects and Data\)"):
            operator()
    out = tmp_path / "exported.txt"       # reading it is fine
    assert bpy.ops.export_scene.creeper_model(filepath=str(out)) == {'FINISHED'}
    assert out.read_text().startswith("name biped")


def test_a_linked_duplicate_of_a_previewing_creature_waits_for_the_preview(best_json, tmp_path):
    """An Alt+D copy shares the mesh that shows the preview's simulated frame: Bake, Evolve,
    Export and Preview refuse it while the preview plays, naming the creature that previews."""
    creature = add_biped(best_json)
    bpy.ops.object.duplicate(linked=True)
    twin = bpy.context.active_object
    twin.name = "twin"
    bpy.context.view_layer.objects.active = creature
    drawn = [tuple(v.co) for v in creature.data.vertices]
    seen = []

    def during_the_preview(scene, depsgraph):
        if seen or [tuple(v.co) for v in creature.data.vertices] == drawn:
            return
        with bpy.context.temp_override(active_object=twin, object=twin, selected_objects=[twin]):
            seen.append([operator.poll() for operator in (
                bpy.ops.creeper.bake, bpy.ops.creeper.evolve, bpy.ops.creeper.preview,
                bpy.ops.export_scene.creeper_model)])
            try:
                bpy.ops.creeper.bake()
            except RuntimeError as e:
                seen.append(str(e))

    bpy.app.handlers.depsgraph_update_post.append(during_the_preview)
    try:
        assert bpy.ops.creeper.preview(seconds=1.0, frames=5) == {'FINISHED'}
    finally:
        bpy.app.handlers.depsgraph_update_post.remove(during_the_preview)
    assert seen[0] == [False] * 4
    assert "twin shares its mesh with biped, which is previewing: stop its preview first " \
           "(Esc)" in seen[1]
    bpy.context.view_layer.objects.active = twin       # and once it has ended, it is free
    out = tmp_path / "twin.txt"
    assert bpy.ops.export_scene.creeper_model(filepath=str(out)) == {'FINISHED'}
    assert [float(v) for v in out.read_text().splitlines()[1].split()[1:3]] == \
        pytest.approx([drawn[0][0], drawn[0][2]])


def test_the_last_bakes_ground_as_ground_object_is_refused(best_json):
    creature = add_biped(best_json)
    bake(creature, seconds=2.0, ground='SEED')
    creature.creeper_bake.ground = 'OBJECT'
    creature.creeper_bake.ground_object = bpy.data.objects["biped Ground"]
    before = scene_state(creature)
    with pytest.raises(RuntimeError, match="ground object biped Ground is part of biped's last "
                                           "bake, which baking again removes"):
        bpy.ops.creeper.bake()
    assert scene_state(creature) == before


def test_rebake_without_its_camera_gives_the_scene_its_own_camera_back(best_json):
    creature = add_biped(best_json)
    bpy.ops.object.camera_add()
    own = bpy.context.active_object
    bpy.context.scene.camera = own
    bpy.context.view_layer.objects.active = creature
    bake(creature, seconds=2.0, ground='FLAT', camera=True)
    assert bpy.context.scene.camera.get("creeper_bake_of") == creature
    bake(creature, seconds=2.0, ground='FLAT', camera=True)
    bake(creature, seconds=2.0, ground='FLAT', camera=False)
    assert bpy.context.scene.camera == own
    bake(creature, seconds=2.0, ground='FLAT', camera=True)
    own.name = "Main Cam"                     # renamed meanwhile: still the scene's own camera
    bake(creature, seconds=2.0, ground='FLAT', camera=False)
    assert bpy.context.scene.camera == own


def test_render_body_draws_muscles_red_and_the_other_lines_plain(best_json):
    creature = add_biped(best_json)
    bake(creature, seconds=1.0, ground='FLAT')
    body = bpy.data.objects[f"{creature.name} Body"]
    assert body.data == creature.data and body.get("creeper_bake_of") == creature
    evaluated = body.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    names = [m.name if m else None for m in mesh.materials]
    index = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("material_index", index)
    evaluated.to_mesh_clear()
    muscles = sum(creature.data.attributes["creeper_muscle"].data[k].value
                  for k in range(len(creature.data.edges)))
    red = np.count_nonzero(index == names.index(f"{creature.name} Muscle"))
    # Eight faces around each tube segment: one segment per muscle edge, no more.
    assert red == 8 * muscles


# --- rendering -------------------------------------------------------------------------------

def creature_pixels(path):
    image = bpy.data.images.load(str(path))
    width, height = image.size
    pixels = np.empty(width * height * 4, dtype=np.float32)
    image.pixels.foreach_get(pixels)
    bpy.data.images.remove(image)
    rgb = pixels.reshape(height, width, 4)[..., :3]
    # The body is orange and its muscles red; ground and sky are green and grey.
    ys, xs = np.nonzero(rgb[..., 0] - rgb[..., 2] > 0.3)
    return xs, ys, width, height


def test_two_rendered_frames_show_the_creature_where_it_walked(best_json, tmp_path):
    creature = add_biped(best_json)
    bake(creature, seconds=8.0, ground='FLAT', camera=False, light=False)
    scene = bpy.context.scene
    first, last = scene.frame_start, scene.frame_end
    path = {}
    centres = {}
    for frame in (first, last):
        scene.frame_set(frame)
        centres[frame] = evaluated_world(creature).mean(axis=0)
    # A still camera that sees the whole walk from the front.
    lo = np.minimum(centres[first], centres[last]) - 1.5
    hi = np.maximum(centres[first], centres[last]) + 1.5
    camera = bpy.data.objects.new("still", bpy.data.cameras.new("still"))
    scene.collection.objects.link(camera)
    camera.data.type = 'ORTHO'
    camera.data.ortho_scale = float(max(hi[0] - lo[0], 2 * (hi[2] - lo[2])))
    camera.location = ((lo[0] + hi[0]) / 2, -20.0, (lo[2] + hi[2]) / 2)
    camera.rotation_euler = (math.pi / 2, 0.0, 0.0)
    scene.camera = camera
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.display.shading.light = 'FLAT'
    scene.display.shading.color_type = 'MATERIAL'
    scene.render.resolution_x, scene.render.resolution_y = 240, 120
    scene.render.resolution_percentage = 100
    for frame in (first, last):
        scene.frame_set(frame)
        scene.render.filepath = str(tmp_path / f"frame{frame}.png")
        bpy.ops.render.render(write_still=True)
        path[frame] = tmp_path / f"frame{frame}.png"

    seen = {}
    for frame in (first, last):
        xs, ys, width, height = creature_pixels(path[frame])
        assert len(xs) > 20, f"frame {frame}: no creature in the render"
        u, v, _ = world_to_camera_view(scene, camera, Vector(centres[frame]))
        seen[frame] = xs.mean()
        # Where the render shows it is where the animation puts it (the median: a few stray
        # pixels of the creature's colours elsewhere in the frame must not move it).
        assert abs(np.median(xs) - u * width) < 0.08 * width
    expected_shift = (world_to_camera_view(scene, camera, Vector(centres[last]))[0]
                      - world_to_camera_view(scene, camera, Vector(centres[first]))[0]) * width
    assert abs(expected_shift) > 4, "the evolved creature should walk far enough to see"
    assert (seen[last] - seen[first]) * expected_shift > 0
    assert abs((seen[last] - seen[first]) - expected_shift) < 0.4 * abs(expected_shift) + 3


def test_terrain_and_physics_not_the_panels_say_so(best_json, ext):
    """The bake's random ground and physics are the run's, those the gait evolved with: while
    the Terrain and Physics panels show those settings nothing is said, once they show others a
    warning is."""
    bake_module = ext("operators.bake")
    creature = add_biped(best_json)
    settings, depsgraph = creature.creeper_bake, bpy.context.evaluated_depsgraph_get()
    settings.ground = 'SEED'
    assert not [w for w in bake_module.replay(creature, settings, depsgraph)["warnings"]
                if "panel" in w]
    creature.creeper.gravity = 1.62
    run = bake_module.replay(creature, settings, depsgraph)
    assert (f"{creature.name}: warning: the physics follows the settings its gait was evolved "
            "with (gravity 9.81 m/s², drag 0.1 1/s, self-collision off), not the Physics "
            "panel's") in run["warnings"]
    assert run["physics"].gravity == 9.81
    creature.creeper.gravity = 9.81
    creature.creeper.bump_height = 0.4
    run = bake_module.replay(creature, settings, depsgraph)
    assert (f"{creature.name}: warning: the random terrain is drawn from the settings its gait "
            "was evolved with (bump height 0.05 m, bump length 1 m, roughness 0.3, slope 0°), "
            "not from the Terrain panel's") in run["warnings"]
    terrain = ext("creeper_addon.terrain")
    evolved_on = terrain.random_terrain(terrain.TerrainParams(), settings.terrain_seed)
    assert np.array_equal(run["terrain"].points, evolved_on.points)
    random = bake_module.replay(creature, settings, depsgraph, random_seed=1)
    assert any("from the engine's defaults" in w for w in random["warnings"])


# --- bad input -------------------------------------------------------------------------------

def test_bake_without_a_genome_is_refused_and_changes_nothing(best_json):
    creature = add_biped(None, name="fresh")
    before = scene_state(creature)
    with pytest.raises(RuntimeError, match="fresh has no evolved gait yet"):
        bpy.ops.creeper.bake()
    assert scene_state(creature) == before


def test_bake_with_a_genome_for_another_mesh_is_refused(best_json, walker):
    creature = walker()
    creature.creeper.best_genome = best_json.read_text()
    before = scene_state(creature)
    with pytest.raises(RuntimeError, match=re.escape("was evolved for model 'biped' (11 points")):
        bpy.ops.creeper.bake()
    assert scene_state(creature) == before


def test_a_bake_past_blenders_last_frame_is_refused(best_json):
    """The scene's range stops at Blender's last frame; keys beyond it would never play."""
    creature = add_biped(best_json)
    settings = creature.creeper_bake
    settings.start_frame = -10
    assert settings.start_frame == 0
    settings.start_frame, settings.seconds = 1048570, 1.0
    before = scene_state(creature)
    with pytest.raises(RuntimeError, match="the bake would end at frame 1048594, past Blender's "
                                           "last frame 1048574: start it earlier or shorten it"):
        bpy.ops.creeper.bake()
    assert scene_state(creature) == before


@pytest.mark.parametrize("kind", ["EMPTY", "CAMERA"])
def test_a_ground_object_that_is_not_a_mesh_or_curve_is_refused(best_json, kind):
    creature = add_biped(best_json)
    bake(creature, seconds=1.0, ground='FLAT')
    data = bpy.data.cameras.new("lens") if kind == 'CAMERA' else None
    other = bpy.data.objects.new("not ground", data)
    bpy.context.scene.collection.objects.link(other)
    creature.creeper_bake.ground = 'OBJECT'
    creature.creeper_bake.ground_object = other
    before = scene_state(creature)
    with pytest.raises(RuntimeError, match=re.escape(
            f"ground object not ground is not a mesh or a curve (it is of type {kind.lower()})")):
        bpy.ops.creeper.bake()
    assert scene_state(creature) == before


@pytest.mark.parametrize("choice, message", [
    ("none", "ground is set to an object, but no ground object is chosen"),
    ("itself", "biped cannot be its own ground"),
    ("upright edge", "ground object hills has no extent along biped's X axis"),
    ("beside", "ground object strip covers x = 1 to 9 m, but the creature's vertices span"),
    ("under", "biped: vertex 1 is drawn below ground object shelf (y = 0.35 m, the ground "
              "0.5 m), and the creature's fixed vertices keep it where it is drawn"),
    ("behind", "ground object plate does not cross biped's drawing plane (its local XZ plane), "
               "so there is no ground under it"),
])
def test_a_missing_or_unusable_ground_object_is_refused(best_json, make_mesh, choice, message):
    creature = add_biped(best_json)
    ground = {"none": None, "itself": creature,
              "upright edge": make_mesh("hills", [(0, 0, 0), (0, 0, 0.5)], [(0, 1)]),
              "beside": make_mesh("strip", [(1, 0, 0), (9, 0, 0)], [(0, 1)]),
              "under": make_mesh("shelf", [(-5, 0, 0.5), (5, 0, 0.5)], [(0, 1)]),
              "behind": make_mesh("plate", [(x, y, 0) for y in (0.5, 3) for x in (-5, 5)],
                                  faces=[(0, 1, 3, 2)])}[choice]
    bpy.context.view_layer.objects.active = creature
    if choice == "under":       # the hip (0.45 m) anchored: the chest (0.35 m) is below 0.5 m
        creature.data.attributes["creeper_fixed"].data[0].value = True
    creature.creeper_bake.ground = 'OBJECT'
    creature.creeper_bake.ground_object = ground
    before = scene_state(creature)
    with pytest.raises(RuntimeError, match=re.escape(message)):
        bpy.ops.creeper.bake()
    assert scene_state(creature) == before


def test_a_stored_genome_that_is_not_json_is_refused(best_json):
    creature = add_biped(None, name="broken")
    creature.creeper.best_genome = best_json.read_text()[:100]
    before = scene_state(creature)
    with pytest.raises(RuntimeError, match="broken's stored genome is not valid JSON"):
        bpy.ops.creeper.bake()
    assert scene_state(creature) == before


def test_bake_from_edit_mode_returns_to_object_mode_with_the_gait(best_json, tmp_path):
    creature = add_biped(best_json)
    bpy.ops.object.mode_set(mode='EDIT')
    bake(creature, seconds=1.0, ground='FLAT')
    assert bpy.context.mode == 'OBJECT' and bpy.context.active_object == creature
    expected, _ = engine_frames(tmp_path, best_json, 1.0)
    bpy.context.scene.frame_set(bpy.context.scene.frame_end)
    assert np.abs(evaluated_world(creature) - expected_world(creature, expected[-1])).max() \
        < TOLERANCE

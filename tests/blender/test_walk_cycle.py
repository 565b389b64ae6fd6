"""creeper.bake in Walk Cycle mode, in real Blender: one seamless loop of the evolved gait, its
root motion on a root bone, in an NLA track; saved, reloaded and exported to glTF and FBX.

A short real evolution (the engine's command line) gives the biped a gait that loops; the
creature carries the genome as creeper.evolve leaves it. The loop is checked against the
engine's own walk cycle of that genome, and the glTF against what Blender's importer reads back.
"""

import importlib.util
import json
import math
import os
import subprocess
import sys

import bpy
import numpy as np
import pytest
from mathutils import Matrix

# The bake tests' helpers (importlib mode puts no test folder on sys.path).
_spec = importlib.util.spec_from_file_location(
    "creeper_test_bake", os.path.join(os.path.dirname(os.path.abspath(__file__)), "test_bake.py"))
_bake_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_bake_tests)
BIPED, add_biped, engine = _bake_tests.BIPED, _bake_tests.add_biped, _bake_tests.engine
evaluated_world, expected_world = _bake_tests.evaluated_world, _bake_tests.expected_world
rig_of, scene_state = _bake_tests.rig_of, _bake_tests.scene_state

FPS = 30
TOLERANCE = 1e-4


@pytest.fixture(scope="module")
def champion(tmp_path_factory):
    """A genome whose gait has a stride: a 12 x 5 evolution of the biped in 8 s trials with the
    paper's GA (seed 1 loops at about 0.41 s a stride with a closure error near 5%; seeds 2-4 fall
    over; the same as tests/cycle_creatures/champions/biped-12x5x8-seed1.json)."""
    out = tmp_path_factory.mktemp("evolved")
    engine("evolve", BIPED, "--out", str(out), "--population", "12", "--generations", "5",
           "--seconds", "8", "--seed", "1", "--workers", "1", "--mutation", "0.1",
           "--final-trials", "0")
    return out / "best.json"


def cycle_biped(champion, name=None, **settings):
    creature = add_biped(champion, name)
    bpy.context.scene.render.fps = FPS
    bake_settings = creature.creeper_bake
    bake_settings.mode = 'CYCLE'
    for key, value in settings.items():
        setattr(bake_settings, key, value)
    assert bpy.ops.creeper.bake() == {'FINISHED'}
    return creature


def engine_cycle(ext, creature, champion, strides=1):
    genome_module = ext("creeper_addon.genome")
    model, _ = ext("operators.mesh_model").model_from_object(creature)
    genome = genome_module.load_genome(str(champion), model)
    return ext("creeper_addon.cycle").walk_cycle(model, genome, strides=strides, fps=FPS)


def channels(action, rig):
    """The action's F-curves for `rig`, through whichever key API this Blender has."""
    if bpy.app.version < (4, 4, 0):
        return list(action.fcurves)
    from bpy_extras.anim_utils import action_get_channelbag_for_slot
    return list(action_get_channelbag_for_slot(action, rig.animation_data.action_slot).fcurves)


def key_values(fcurve):
    co = np.empty(len(fcurve.keyframe_points) * 2)
    fcurve.keyframe_points.foreach_get("co", co)
    return co.reshape(-1, 2)


ROOT_FORWARD = 'pose.bones["root"].location'


def test_a_walk_cycle_is_one_seamless_loop_that_walks_on_with_its_root(champion, ext):
    creature = cycle_biped(champion)
    expected = engine_cycle(ext, creature, champion)
    n = expected.frame_count
    settings = creature.creeper_bake
    assert settings.cycle_frames == n and settings.cycle_strides == 1
    assert settings.cycle_period_s == pytest.approx(expected.period_s)
    assert settings.cycle_stride_m == pytest.approx(expected.stride_m)
    assert settings.cycle_speed_m_s == pytest.approx(expected.speed_m_s)
    assert settings.cycle_closure_pct == pytest.approx(expected.closure_error_pct)
    assert settings.cycle_confirmed_by == " and ".join(expected.confirmed_by())

    rig = rig_of(creature)
    action = rig.animation_data.action
    assert action.name == "biped Walk" and action.use_fake_user
    assert action.use_frame_range and action.use_cyclic
    assert tuple(action.frame_range) == (1.0, 1.0 + n)
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == (1, n)

    bones = rig.data.bones
    assert bones["root"].parent is None and not bones["root"].use_deform
    assert all(b.parent == bones["root"] for b in bones if b.name != "root")
    assert len(bones) == len(creature.data.edges) + 1

    fcurves = channels(action, rig)
    forward = [f for f in fcurves if f.data_path == ROOT_FORWARD and f.array_index == 0]
    assert len(forward) == 1
    for fcurve in fcurves:
        keys = key_values(fcurve)
        assert keys[0, 0] == 1 and keys[-1, 0] == 1 + n and len(keys) == n + 1
        modes = [(m.type, m.mode_before, m.mode_after) for m in fcurve.modifiers]
        if fcurve in forward:
            assert modes == [('CYCLES', 'REPEAT_OFFSET', 'REPEAT_OFFSET')]
            assert keys[-1, 1] - keys[0, 1] == pytest.approx(expected.stride_m, abs=1e-6)
        else:
            assert modes == [('CYCLES', 'REPEAT', 'REPEAT')]
            assert keys[-1, 1] == keys[0, 1], fcurve.data_path

    tracks = rig.animation_data.nla_tracks
    assert [t.name for t in tracks] == ["biped Walk"]
    assert [s.action for s in tracks[0].strips] == [action]

    # Every frame is the engine's loop with its root motion; beyond the loop it walks on.
    assert_walks(creature, expected, list(range(1, n + 2)) + [2 * n + 4, 3 * n + 1])
    # And so does the follow camera, at the loop's speed.
    camera = scene.camera
    assert camera.name == "biped Camera"
    seen = []
    for frame in (2, 2 + n, 2 + 3 * n):
        scene.frame_set(frame)
        seen.append(camera.matrix_world.translation.copy())
    assert seen[1].x - seen[0].x == pytest.approx(expected.stride_m, abs=1e-5)
    assert seen[2].x - seen[0].x == pytest.approx(3 * expected.stride_m, abs=1e-5)
    assert seen[2].z == pytest.approx(seen[0].z, abs=1e-6)


def assert_walks(creature, expected, frames, unit=1.0):
    """The creature's deformed mesh at each frame is the engine's loop with its root motion
    (`unit` metres per Blender unit), repeated with its offset past its end."""
    world, n = expected.with_root(), expected.frame_count
    for frame in frames:
        bpy.context.scene.frame_set(frame)
        loops, within = divmod(frame - 1, n)
        seen = (world[within] + [loops * expected.strides * expected.stride_m, 0.0]) / unit
        assert np.abs(evaluated_world(creature) - expected_world(creature, seen)).max() \
            < TOLERANCE / unit, frame


def test_a_cycle_in_a_scene_in_centimetres_walks_in_metres(champion, ext):
    units = bpy.context.scene.unit_settings
    units.system, units.scale_length = 'METRIC', 0.01
    creature = cycle_biped(champion)
    expected = engine_cycle(ext, creature, champion)
    assert creature.creeper_bake.cycle_stride_m == pytest.approx(expected.stride_m)
    assert_walks(creature, expected, [1, 5, expected.frame_count + 1, 2 * expected.frame_count + 3],
                 unit=0.01)


def test_in_place_the_loop_has_no_root_motion(champion, ext):
    creature = cycle_biped(champion, in_place=True)
    expected = engine_cycle(ext, creature, champion)
    rig = rig_of(creature)
    fcurves = channels(rig.animation_data.action, rig)
    assert fcurves and not [f for f in fcurves if f.data_path.startswith('pose.bones["root"]')]
    assert "root" in rig.data.bones
    scene = bpy.context.scene
    for frame in (1, 5):
        scene.frame_set(frame)
        assert np.abs(evaluated_world(creature)
                      - expected_world(creature, expected.frames[frame - 1])).max() < TOLERANCE
    scene.frame_set(1)
    first = evaluated_world(creature)
    scene.frame_set(1 + 3 * expected.frame_count)
    assert np.abs(evaluated_world(creature) - first).max() < TOLERANCE
    # The rig is no child of the creature (FBX could not import it back) but follows it.
    assert rig.parent is None and rig.constraints["Creeper Follow"].target == creature
    creature.matrix_world = Matrix.LocRotScale((2.0, -1.0, 0.5),
                                               Matrix.Rotation(math.radians(40), 3, 'Z'),
                                               (-1.0, 1.0, 2.0))          # mirrored, stretched
    for frame in (1, 7):
        scene.frame_set(frame)
        assert np.abs(evaluated_world(creature)
                      - expected_world(creature, expected.frames[frame - 1])).max() < TOLERANCE


SPIN_FRAMES = 24


def spinning_foot(cycle_module, model, fps):
    """A hand-made loop of the biped, for the rig alone: its right foot (ankle 8, heel 9, toe 10)
    goes once round its ankle per loop while its root travels 0.3 m; the walker of a gait that
    spins a bone. Returns (cycle, world(t)): where the points are t frames into the bake."""
    def world(t):
        angle = 2 * np.pi * t / SPIN_FRAMES
        points = model.points.copy()
        c, s = np.cos(angle), np.sin(angle)
        for k in (9, 10):
            r = model.points[k] - model.points[8]
            points[k] = model.points[8] + [c * r[0] - s * r[1], s * r[0] + c * r[1]]
        return points + [0.3 * t / SPIN_FRAMES, 0.0]

    frames = np.array([world(t) for t in range(SPIN_FRAMES + 1)])
    root = np.zeros((SPIN_FRAMES + 1, 2))
    root[:, 0] = frames[:, 0, 0] - frames[0, 0, 0]
    frames = frames - root[:, None, :]
    frames[-1] = frames[0]
    none = np.zeros(frames.shape[:2], bool)
    cycle = cycle_module.Cycle(
        model_name=model.name, fps=fps, strides=1, period_s=SPIN_FRAMES / fps,
        period_frames=float(SPIN_FRAMES), stride_m=0.3, speed_m_s=0.3 * fps / SPIN_FRAMES,
        closure_error_pct=0.0, match_pct=0.0, slide_mm=0.0, start_time=3.0,
        body_length=model.body_length, frames=frames, root=root, touch=none, planted=none)
    return cycle, world


def test_a_bone_turning_round_once_per_loop_ends_the_loop_on_its_first_key(champion, ext,
                                                                            monkeypatch):
    """Quaternion keys of a bone that turns round once per loop would end on -q of the first:
    its bones are keyed by their angle about Z instead, which runs on a turn per loop, and the
    loop plays on without a jump, between frames too."""
    cycle_module, made = ext("creeper_addon.cycle"), {}

    def walk_cycle(model, genome, strides=1, fps=FPS, **_):
        made["cycle"], made["world"] = spinning_foot(cycle_module, model, fps)
        return made["cycle"]

    monkeypatch.setattr(ext("operators.bake"), "walk_cycle", walk_cycle)
    creature = cycle_biped(champion)
    rig = rig_of(creature)
    model, _ = ext("operators.mesh_model").model_from_object(creature)
    names = ext("creeper_addon.bake_rig").bone_names(model)
    # The bones that turn round once: the foot's own, and a muscle from the knee, inside the toe's
    # circle, to the toe.
    path = np.array([made["world"](t) for t in np.linspace(0, SPIN_FRAMES, 97)])
    along = path[:, model.lines[:, 1]] - path[:, model.lines[:, 0]]
    turns = np.unwrap(np.arctan2(along[..., 1], along[..., 0]), axis=0)
    turns = np.rint((turns[-1] - turns[0]) / (2 * np.pi)).astype(int)
    foot = {name for name, turn in zip(names, turns) if turn % 2}
    assert len(foot) == 4 and set(np.abs(turns)) == {0, 1}
    for name in names:
        assert rig.pose.bones[name].rotation_mode == ('XYZ' if name in foot else 'QUATERNION')
    for fcurve in channels(rig.animation_data.action, rig):
        keys = key_values(fcurve)
        modes = [(m.type, m.mode_before, m.mode_after) for m in fcurve.modifiers]
        if fcurve.data_path.endswith("rotation_euler"):
            assert fcurve.array_index == 2 and fcurve.data_path.split('"')[1] in foot
            assert modes == [('CYCLES', 'REPEAT_OFFSET', 'REPEAT_OFFSET')]
            assert abs(keys[-1, 1] - keys[0, 1]) == pytest.approx(2 * np.pi, abs=1e-5)
        elif fcurve.data_path != ROOT_FORWARD:
            assert keys[-1, 1] == keys[0, 1], fcurve.data_path
    scene = bpy.context.scene
    for t in (0, 5, SPIN_FRAMES - 1, SPIN_FRAMES - 0.5, SPIN_FRAMES, SPIN_FRAMES + 0.5,
              SPIN_FRAMES + 1, 2 * SPIN_FRAMES + 7.5):
        scene.frame_set(1 + int(t), subframe=t - int(t))
        seen = expected_world(creature, made["world"](t))
        # Between keys a bone's head moves along the chord of its point's circle (15° of arc:
        # within 3 mm); a bone swung through another rotation would miss by its length.
        tolerance = TOLERANCE if t == int(t) else 3e-3
        assert np.abs(evaluated_world(creature) - seen).max() < tolerance, t


def test_strides_that_do_not_repeat_are_refused_and_change_nothing(champion):
    creature = add_biped(champion)
    before = scene_state(creature)
    bpy.context.scene.render.fps = FPS
    creature.creeper_bake.mode, creature.creeper_bake.strides = 'CYCLE', 2
    # This champion's two strides do not repeat (in its 7 s after the warm-up, nor in any
    # stretch): the engine's refusal, scene unchanged.
    with pytest.raises(RuntimeError, match="biped: no (repeating stride|stride repeats)"):
        bpy.ops.creeper.bake()
    assert scene_state(creature) == before


def test_rebaking_a_cycle_replaces_that_creatures_cycle_only(champion):
    first = cycle_biped(champion, name="first")
    second = cycle_biped(champion, name="second")
    second_rig, second_action = rig_of(second), rig_of(second).animation_data.action
    # The animator keeps first's gait by renaming it, then bakes another beside it.
    kept = rig_of(first).animation_data.action
    kept.name = rig_of(first).animation_data.nla_tracks[0].name = "first Run"
    cycle_biped_again = first.creeper_bake
    bpy.context.view_layer.objects.active = first
    cycle_biped_again.in_place = True
    assert bpy.ops.creeper.bake() == {'FINISHED'}
    walks = sorted(a.name for a in bpy.data.actions if a.name.endswith(("Walk", "Run")))
    assert walks == ["first Run", "first Walk", "second Walk"]
    assert rig_of(second) == second_rig and second_rig.animation_data.action == second_action
    assert [t.name for t in second_rig.animation_data.nla_tracks] == ["second Walk"]
    rig = rig_of(first)
    assert rig.animation_data.action == bpy.data.actions["first Walk"]
    tracks = {t.name: [s.action for s in t.strips] for t in rig.animation_data.nla_tracks}
    assert tracks == {"first Walk": [bpy.data.actions["first Walk"]], "first Run": [kept]}
    # A full take replaces the cycle, and the panel no longer shows its figures.
    cycle_biped_again.mode = 'FULL'
    assert bpy.ops.creeper.bake() == {'FINISHED'}
    assert "first Walk" not in bpy.data.actions and cycle_biped_again.cycle_frames == 0
    assert "second Walk" in bpy.data.actions
    assert [t.name for t in rig_of(first).animation_data.nla_tracks] == ["first Run"]


def test_a_saved_cycle_reloads_as_it_was(champion, tmp_path):
    creature = cycle_biped(champion)
    n = creature.creeper_bake.cycle_frames
    scene = bpy.context.scene
    here = []
    for frame in (1, 4, n + 3):
        scene.frame_set(frame)
        here.append(evaluated_world(creature))
    path = str(tmp_path / "cycle.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    creature = bpy.data.objects["biped"]
    rig = rig_of(creature)
    action = rig.animation_data.action
    assert action.name == "biped Walk" and action.use_cyclic and action.use_fake_user
    assert tuple(action.frame_range) == (1.0, 1.0 + n)
    assert [t.name for t in rig.animation_data.nla_tracks] == ["biped Walk"]
    assert creature.creeper_bake.cycle_frames == n
    for frame, positions in zip((1, 4, n + 3), here):
        bpy.context.scene.frame_set(frame)
        assert np.array_equal(evaluated_world(creature), positions)


def select_only(*objects):
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[0]


def test_the_cycle_rig_exports_to_gltf_and_fbx_as_one_looping_clip(champion, tmp_path):
    creature = cycle_biped(champion)
    rig, n = rig_of(creature), creature.creeper_bake.cycle_frames
    select_only(rig, creature)
    gltf = str(tmp_path / "walk.gltf")
    export_gltf(tmp_path, gltf, rig, creature)
    fbx = str(tmp_path / "walk.fbx")
    # One take per NLA strip, not one per Action in the file (the camera's would be one).
    assert bpy.ops.export_scene.fbx(filepath=fbx, use_selection=True,
                                    object_types={'ARMATURE', 'MESH'},
                                    bake_anim_use_all_actions=False) == {'FINISHED'}
    exported = json.loads(open(gltf).read())
    assert len(exported["animations"]) == 1 and len(exported["skins"]) == 1
    assert len(exported["skins"][0]["joints"]) == len(rig.data.bones)

    bpy.ops.wm.read_homefile(app_template="", use_empty=True)
    assert not bpy.data.actions
    assert bpy.ops.import_scene.gltf(filepath=gltf) == {'FINISHED'}
    bone_actions = [a for a in bpy.data.actions if any('pose.bones' in f.data_path for f in
                                                       _all_fcurves(a))]
    assert len(bone_actions) == 1
    action = bone_actions[0]
    start, end = action.frame_range
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    assert abs((end - start) / fps - n / FPS) <= 1.0 / FPS
    armature = next(o for o in bpy.data.objects if o.type == 'ARMATURE')
    mesh = next(o for o in bpy.data.objects if o.type == 'MESH')
    assert [m.object for m in mesh.modifiers if m.type == 'ARMATURE'] == [armature]
    armature.animation_data.action = action
    if bpy.app.version >= (4, 4, 0) and armature.animation_data.action_slot is None:
        armature.animation_data.action_slot = action.slots[0]
    poses = []
    for frame in (start, end):
        # The importer keys at the scene's own frame rate: the ends may fall between frames.
        bpy.context.scene.frame_set(int(frame), subframe=frame - int(frame))
        root = armature.pose.bones["root"].matrix
        poses.append([np.array(root.inverted() @ b.matrix) for b in armature.pose.bones
                      if b.name != "root"])
    assert np.abs(np.array(poses[0]) - np.array(poses[1])).max() < 1e-4

    bpy.ops.wm.read_homefile(app_template="", use_empty=True)
    assert bpy.ops.import_scene.fbx(filepath=fbx) == {'FINISHED'}
    assert sorted(o.type for o in bpy.data.objects) == ['ARMATURE', 'MESH']
    (take,) = bpy.data.actions
    start, end = take.frame_range
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    assert take.name.endswith("biped Walk") and abs((end - start) / fps - n / FPS) <= 1.0 / FPS


GLTF_EXPORT = """
import os, sys
import bpy
blend, gltf, names = sys.argv[-3], sys.argv[-2], sys.argv[-1].split("|")
bpy.ops.wm.open_mainfile(filepath=blend)
for obj in bpy.context.view_layer.objects:
    obj.select_set(obj.name in names)
bpy.context.view_layer.objects.active = bpy.data.objects[names[0]]
# The stick figure is edges: glTF lines, skinned to the rig.
result = bpy.ops.export_scene.gltf(filepath=gltf, export_format='GLTF_SEPARATE',
                                   use_selection=True, use_mesh_edges=True)
print("EXPORTED", sorted(result), flush=True)
# Blender 4.2's bpy crashes on leaving Python once its glTF exporter has run (a file written,
# even of the default cube): leave without the interpreter's teardown.
os._exit(0)
"""


def export_gltf(tmp_path, gltf, *objects):
    """Export `objects` (selected, the first active) to glTF with Blender's own exporter, in a
    Blender of its own opening this file as saved."""
    blend = str(tmp_path / "export.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend, copy=True)
    result = subprocess.run([sys.executable, "-c", GLTF_EXPORT, blend, gltf,
                             "|".join(o.name for o in objects)], capture_output=True, text=True)
    assert result.returncode == 0 and "EXPORTED ['FINISHED']" in result.stdout, result.stderr


def _all_fcurves(action):
    if bpy.app.version < (4, 4, 0):
        return list(action.fcurves)
    return [f for layer in action.layers for strip in layer.strips
            for bag in strip.channelbags for f in bag.fcurves]


def test_a_gait_that_falls_is_refused_with_the_engines_message_and_changes_nothing(ext):
    creature = add_biped(None, name="faller")
    bpy.context.scene.render.fps = FPS
    model, _ = ext("operators.mesh_model").model_from_object(creature)
    controller = ext("creeper_addon.controller")
    length = controller.genome_length(controller.n_inputs(model), controller.DEFAULT_HIDDEN,
                                      controller.n_outputs(model))
    genes = controller.random_genes(np.random.default_rng(0), 1, length)[0]
    genome = ext("creeper_addon.genome").make_genome(model, genes, controller.DEFAULT_HIDDEN)
    creature.creeper.best_genome = json.dumps(genome.to_dict())
    creature.creeper_bake.mode = 'CYCLE'
    before = scene_state(creature)
    with pytest.raises(RuntimeError, match=r"biped falls over on flat ground after \d"):
        bpy.ops.creeper.bake()
    assert scene_state(creature) == before
    assert creature.creeper_bake.cycle_frames == 0

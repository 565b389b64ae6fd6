"""creeper.preview in real Blender: the live simulation moves the mesh through the engine's own
trajectory, then puts every vertex back bit for bit. Background mode has no timers, so the
operator plays its frames synchronously; a depsgraph handler sees each one as the viewport would.
"""

import bpy
import numpy as np
import pytest

from tests.blender.test_bake import TOLERANCE, add_biped, bake, best_json, engine_frames  # noqa: F401


def mesh_co(obj):
    co = np.empty(len(obj.data.vertices) * 3, dtype=np.float32)
    obj.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


class Recorder:
    """The creature's own mesh coordinates at every depsgraph update."""

    def __init__(self, obj):
        self.obj, self.seen = obj, []
        self.also = lambda: None

    def __call__(self, scene, depsgraph):
        self.seen.append(mesh_co(self.obj).copy())
        self.also()

    def shown(self, count):
        """The last `count` updates before the final one (which is the restore), in XZ."""
        return np.array([co[:, [0, 2]] for co in self.seen[-count - 1:-1]])


@pytest.fixture
def watch():
    handlers = bpy.app.handlers.depsgraph_update_post
    recorders = []

    def start(obj):
        recorders.append(Recorder(obj))
        handlers.append(recorders[-1])
        return recorders[-1]

    yield start
    for recorder in recorders:
        handlers.remove(recorder)


@pytest.mark.parametrize("network", ["BEST", "RANDOM"])
def test_preview_plays_the_engines_simulation_and_restores_the_mesh(best_json, tmp_path, watch,
                                                                   network):
    creature = add_biped(best_json)
    creature.creeper_bake.ground = 'SEED'
    creature.creeper_bake.terrain_seed = 4
    rest = mesh_co(creature).copy()
    objects = sorted(bpy.data.objects.keys())
    recorder = watch(creature)
    assert bpy.ops.creeper.preview(network=network, seed=4, seconds=3.0) == {'FINISHED'}

    genome = best_json if network == 'BEST' else None
    expected, _ = engine_frames(tmp_path, genome, 3.0, "rough", seed=4)
    assert len(recorder.seen) >= len(expected) + 1
    shown = recorder.shown(len(expected))
    assert np.abs(shown - expected).max() < TOLERANCE
    assert np.ptp(shown[..., 0]) > 0.01, "the mesh should have moved"
    assert np.array_equal(recorder.seen[-1], rest) and np.array_equal(mesh_co(creature), rest)
    assert sorted(bpy.data.objects.keys()) == objects
    assert not creature.creeper_bake.created, "the preview's ground is no bake of the creature"


def test_preview_of_a_baked_creature_mutes_its_rig_and_restores_it(best_json, watch):
    creature = add_biped(best_json)
    bake(creature, seconds=1.0, ground='FLAT')
    rest = mesh_co(creature).copy()
    recorder = watch(creature)
    readers = (bpy.ops.creeper.bake, bpy.ops.creeper.evolve, bpy.ops.export_scene.creeper_model)
    can_read = []
    recorder.also = lambda: can_read.append([op.poll() for op in readers])
    assert bpy.ops.creeper.preview(seconds=1.0, frames=10) == {'FINISHED'}
    assert len(recorder.seen) >= 10
    # While the mesh shows a simulated frame, nothing may bake, evolve or export it.
    assert can_read and not any(any(polls) for polls in can_read[1:-1])
    assert all(op.poll() for op in readers)
    assert not np.array_equal(recorder.seen[5], rest)
    assert np.array_equal(mesh_co(creature), rest)
    assert creature.modifiers[0].type == 'ARMATURE' and creature.modifiers[0].show_viewport


def test_preview_without_a_genome_is_refused():
    creature = add_biped(None, name="fresh")
    rest = mesh_co(creature).copy()
    with pytest.raises(RuntimeError, match="fresh has no evolved gait yet"):
        bpy.ops.creeper.preview()
    assert np.array_equal(mesh_co(creature), rest)


def test_preview_of_a_creature_with_shape_keys_is_refused(best_json):
    """Its shape keys would hold the evaluated mesh still while Preview reported a walk."""
    creature = add_biped(best_json, name="keyed")
    creature.shape_key_add(name="Basis")
    creature.shape_key_add(name="Smile")
    rest = mesh_co(creature).copy()
    with pytest.raises(RuntimeError, match="keyed has shape keys, so Preview cannot move its "
                                           "vertices: Bake its gait instead"):
        bpy.ops.creeper.preview(frames=5)
    assert np.array_equal(mesh_co(creature), rest)


def baked_list(creature):
    return [(item.kind, item.block) for item in creature.creeper_bake.created]


def test_a_file_saved_during_a_preview_is_the_scene_without_it(best_json, tmp_path):
    """Ctrl+S while a preview plays: the file holds the drawn creature and its own bake, not the
    frame on show nor the preview's ground, and the preview goes on with both after the save."""
    creature = add_biped(best_json)
    bake(creature, seconds=1.0, ground='FLAT')
    rest = mesh_co(creature).copy()
    kinds = ("objects", "meshes", "materials")
    scene = {kind: sorted(getattr(bpy.data, kind).keys()) for kind in kinds}
    baked = baked_list(creature)
    path = tmp_path / "during.blend"
    moved, playing = [], []

    def save_midway(scene, depsgraph):
        if not moved and not np.array_equal(mesh_co(creature), rest):
            moved.append(mesh_co(creature).copy())
            playing.append(sorted(bpy.data.objects.keys()))
            bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
            moved.append(mesh_co(creature).copy())
            playing.append(sorted(bpy.data.objects.keys()))

    bpy.app.handlers.depsgraph_update_post.append(save_midway)
    try:
        assert bpy.ops.creeper.preview(seconds=1.0, frames=8) == {'FINISHED'}
    finally:
        bpy.app.handlers.depsgraph_update_post.remove(save_midway)
    # The preview went on showing its frame, on its own ground, after the save.
    assert np.array_equal(moved[0], moved[1])
    assert len(playing[0]) == len(scene["objects"]) + 1 and playing[1] == playing[0]
    # And once it ended, the creature's bake is the one it had.
    assert baked_list(creature) == baked
    name = creature.name
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert {kind: sorted(getattr(bpy.data, kind).keys()) for kind in kinds} == scene
    saved = bpy.data.objects[name]
    assert baked_list(saved) == baked
    assert np.array_equal(mesh_co(saved), rest)
    assert all(m.show_viewport for m in saved.modifiers if m.type == 'ARMATURE')


def test_a_preview_whose_ground_was_deleted_ends_cleanly(best_json):
    """The person may delete the preview's ground while it plays: the end removes the rest of
    it (its mesh and material) without a traceback."""
    creature = add_biped(best_json)
    scene = {kind: sorted(getattr(bpy.data, kind).keys()) for kind in ("objects", "meshes",
                                                                        "materials")}

    def delete_ground(scene, depsgraph):
        ground = [obj for obj in bpy.data.objects if obj.name.startswith("biped Ground")]
        if ground:
            bpy.data.objects.remove(ground[0])

    bpy.app.handlers.depsgraph_update_post.append(delete_ground)
    try:
        assert bpy.ops.creeper.preview(seconds=1.0, frames=4) == {'FINISHED'}
    finally:
        bpy.app.handlers.depsgraph_update_post.remove(delete_ground)
    assert {kind: sorted(getattr(bpy.data, kind).keys()) for kind in scene} == scene


def _during_preview(act, frames=4):
    """Run a preview of the active creature, calling act() once midway (from the second
    depsgraph update, when the preview shows a frame on its ground)."""
    updates = []

    def midway(scene, depsgraph):
        updates.append(1)
        if len(updates) == 2:
            act()

    bpy.app.handlers.depsgraph_update_post.append(midway)
    try:
        assert bpy.ops.creeper.preview(seconds=1.0, frames=frames) == {'FINISHED'}
    finally:
        bpy.app.handlers.depsgraph_update_post.remove(midway)
    assert len(updates) >= 2


def _ground_scenes():
    return sorted(scene.name for scene in bpy.data.scenes
                  if any(o.name.startswith("biped Ground") for o in scene.objects))


def test_a_save_from_another_scene_leaves_the_previews_ground_in_its_own(best_json, tmp_path):
    add_biped(best_json)
    other = bpy.data.scenes.new("Other")
    seen = []

    def save_from_the_other_scene():
        seen.append(_ground_scenes())
        with bpy.context.temp_override(scene=other, view_layer=other.view_layers[0]):
            bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "a.blend"), copy=True)
        seen.append(_ground_scenes())

    _during_preview(save_from_the_other_scene)
    assert seen == [["Scene"], ["Scene"]]


def test_a_preview_ground_deleted_before_a_save_stays_deleted(best_json, tmp_path):
    add_biped(best_json)
    seen = []

    def delete_then_save():
        bpy.data.objects.remove(next(o for o in bpy.data.objects
                                     if o.name.startswith("biped Ground")))
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "a.blend"), copy=True)
        seen.append(_ground_scenes())

    _during_preview(delete_then_save)
    assert seen == [[]]


def test_a_preview_ground_taken_out_of_every_collection_stays_out_after_a_save(best_json,
                                                                             tmp_path):
    add_biped(best_json)
    seen = []

    def unlink_then_save():
        ground = next(o for o in bpy.data.objects if o.name.startswith("biped Ground"))
        for collection in ground.users_collection:
            collection.objects.unlink(ground)
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "a.blend"), copy=True)
        seen.append(_ground_scenes())

    _during_preview(unlink_then_save)
    assert seen == [[]]


def test_flat_ground_lies_under_a_creature_drawn_far_from_its_origin(best_json):
    """As `simulate --terrain flat`: the line y = 0 reaches under the creature wherever it is."""
    creature = add_biped(best_json)
    for vertex in creature.data.vertices:
        vertex.co.x += 500.0
    creature.creeper_bake.ground = 'FLAT'
    assert bpy.ops.creeper.preview(network='RANDOM', seconds=0.5, frames=2) == {'FINISHED'}

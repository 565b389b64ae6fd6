"""Pairs of limbs in Blender: Mark Pair and Clear Pair write the creeper_pair edge attribute, the
pairs survive a save and reload and the text format both ways, a bad pair is named on the mesh,
and a paired creature evolves a symmetric controller."""

import json

import bmesh
import bpy
import pytest


def select_edges(obj, edges):
    """Select exactly `edges` in edit mode, as clicking them in edge select mode does (an edge
    between two selected vertices is not selected with them)."""
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_mode(type='EDGE')
    bm = bmesh.from_edit_mesh(obj.data)
    for v in bm.verts:
        v.select = False
    for e in bm.edges:
        e.select = e.index in edges
        for v in e.verts:
            v.select = v.select or e.select
    bmesh.update_edit_mesh(obj.data)


@pytest.fixture
def pairs_of(ext):
    """The pairs (line indices) of the creature, as the extension reads it (in edit mode too)."""
    model_from_object = ext("operators.mesh_model").model_from_object
    return lambda obj: model_from_object(obj)[0].pairs.tolist()


def quad(make_mesh):
    """A body on four legs, each leg one muscle (edges 4-7), drawn in the front plane."""
    return make_mesh("quad", [(0, 1), (1, 1), (0.5, 1.3), (-0.1, 0), (0.1, 0), (0.9, 0), (1.1, 0)],
                     [(0, 1), (1, 2), (2, 0), (0, 3), (0, 4), (2, 3), (2, 4), (1, 5), (1, 6),
                      (2, 5)], muscles=(5, 6, 7, 8))


def test_mark_pair_pairs_two_muscles_and_survives_save_and_reload(walker, pairs_of, ext,
                                                                   tmp_path):
    obj = walker()
    bpy.ops.object.mode_set(mode='EDIT')
    select_edges(obj, {5, 6})
    assert bpy.ops.creeper.mark_pair() == {'FINISHED'}
    assert obj.mode == 'EDIT'
    assert pairs_of(obj) == [[5, 6]]
    bpy.ops.object.mode_set(mode='OBJECT')
    blend = str(tmp_path / "paired.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    bpy.ops.wm.read_homefile(app_template="", use_empty=True)
    assert "walker" not in bpy.data.objects
    bpy.ops.wm.open_mainfile(filepath=blend)
    again = bpy.data.objects["walker"]
    attribute = again.data.attributes["creeper_pair"]
    assert (attribute.domain, attribute.data_type) == ('EDGE', 'INT')
    assert pairs_of(again) == [[5, 6]]
    # The text format carries it both ways.
    out = tmp_path / "walker.txt"
    bpy.context.view_layer.objects.active = again
    assert bpy.ops.export_scene.creeper_model(filepath=str(out)) == {'FINISHED'}
    assert out.read_text().splitlines()[-1] == "pair 5 6"
    assert bpy.ops.import_scene.creeper_model(filepath=str(out)) == {'FINISHED'}
    imported = bpy.context.active_object
    assert imported != again and pairs_of(imported) == [[5, 6]]
    engine = ext("creeper_addon.model")
    assert ext("operators.mesh_model").model_from_object(imported)[0] == engine.read_model(out)[0]


def test_a_new_pair_ends_the_old_pairs_of_its_muscles_and_clear_pair_clears_both(make_mesh,
                                                                                 pairs_of):
    obj = quad(make_mesh)
    bpy.ops.object.mode_set(mode='EDIT')
    select_edges(obj, {5, 7})
    bpy.ops.creeper.mark_pair()
    select_edges(obj, {6, 8})
    bpy.ops.creeper.mark_pair()
    assert pairs_of(obj) == [[5, 7], [6, 8]]
    select_edges(obj, {5, 6})           # each had a partner: 7 and 8 are left unpaired
    assert bpy.ops.creeper.mark_pair() == {'FINISHED'}
    assert pairs_of(obj) == [[5, 6]]
    select_edges(obj, {6})
    assert bpy.ops.creeper.clear_pair() == {'FINISHED'}
    assert pairs_of(obj) == []


def test_clear_muscle_ends_the_pairs_of_its_edges(make_mesh, pairs_of):
    obj = quad(make_mesh)
    for edges in ({5, 7}, {6, 8}):
        select_edges(obj, edges)
        bpy.ops.creeper.mark_pair()
    select_edges(obj, {7})
    assert bpy.ops.creeper.clear_muscle() == {'FINISHED'}
    assert pairs_of(obj) == [[6, 8]]        # a valid creature: 5 is a muscle without a partner


@pytest.mark.parametrize("edges, message", [
    ({5}, "quad: select exactly two muscle edges to pair, not 1"),
    ({5, 6, 7}, "quad: select exactly two muscle edges to pair, not 3"),
    ({0, 5}, "quad: edge 0 is not a muscle; only muscles are pairs of limbs"),
])
def test_mark_pair_refuses_anything_but_two_muscles_and_changes_nothing(make_mesh, mesh_state,
                                                                        edges, message):
    obj = quad(make_mesh)
    bpy.ops.object.mode_set(mode='EDIT')
    select_edges(obj, edges)
    bpy.ops.object.mode_set(mode='OBJECT')
    before = mesh_state(obj)
    bpy.ops.object.mode_set(mode='EDIT')
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.creeper.mark_pair()
    assert obj.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')
    assert mesh_state(obj) == before


def test_clear_pair_needs_a_selection(make_mesh):
    obj = quad(make_mesh)
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='DESELECT')
    assert bpy.ops.creeper.clear_pair() == {'CANCELLED'}


@pytest.mark.parametrize("ids, message, edges", [
    ({5: 4}, "quad: pair 4 is on 1 edge (5); a pair joins exactly two muscles", {5}),
    ({5: 2, 6: 2, 7: 2}, "quad: pair 2 is on 3 edges (5, 6, 7)", {5, 6, 7}),
    ({5: 1, 0: 1}, "quad: pair 0 5: edge 0 is not a muscle", {0}),
])
def test_check_creature_names_and_selects_a_bad_pair(make_mesh, ids, message, edges):
    """As an extrude (which copies an edge's pair id) or a cleared muscle leaves one."""
    obj = quad(make_mesh)
    attribute = obj.data.attributes.new("creeper_pair", 'INT', 'EDGE')
    for k, value in ids.items():
        attribute.data[k].value = value
    with pytest.raises(RuntimeError, match=message.replace("(", r"\(").replace(")", r"\)")):
        bpy.ops.creeper.check_model()
    selected = {e.index for e in obj.data.edges if e.select}
    assert selected == edges


def test_a_paired_creature_evolves_a_symmetric_controller(make_mesh, ext):
    obj = quad(make_mesh)
    bpy.ops.object.mode_set(mode='EDIT')
    select_edges(obj, {5, 7})
    bpy.ops.creeper.mark_pair()
    bpy.ops.object.mode_set(mode='OBJECT')
    for name, value in dict(population=6, generations=2, seconds=1.0, workers=1, seed=3,
                            hidden=4).items():
        setattr(obj.creeper, name, value)
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    s = obj.creeper
    assert s.status == 'DONE'
    genome = json.loads(s.best_genome)
    assert genome["pairs"] == [[0, 2]] and genome["settings"]["pairs"] is True
    # 7 points and 4 muscles: 15 inputs; 3 output neurons have genes, not 4.
    assert len(genome["genes"]) == 4 * (15 + 5) + 3 * (4 + 5)
    with open(f"{s.run_dir}/model.txt") as f:
        assert f.read().splitlines()[-1] == "pair 5 7"
    # Its replay (Preview Best) runs the same expanded controller.
    assert bpy.ops.creeper.preview(network='BEST', seconds=1.0, frames=10) == {'FINISHED'}


def test_pairs_of_limbs_off_evolves_every_muscle_alone_and_load_run_restores_it(make_mesh):
    obj = quad(make_mesh)
    select_edges(obj, {5, 7})
    bpy.ops.creeper.mark_pair()
    bpy.ops.object.mode_set(mode='OBJECT')
    for name, value in dict(population=4, generations=1, seconds=0.5, workers=1, hidden=4,
                            pairs=False).items():
        setattr(obj.creeper, name, value)
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    genome = json.loads(obj.creeper.best_genome)
    assert genome["pairs"] == [] and len(genome["genes"]) == 4 * (15 + 5) + 4 * (4 + 5)
    run_dir = obj.creeper.run_dir
    obj.creeper.pairs = True
    assert bpy.ops.creeper.load_run(filepath=run_dir) == {'FINISHED'}
    assert obj.creeper.pairs is False

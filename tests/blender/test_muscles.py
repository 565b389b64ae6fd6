"""Marking and clearing muscles in edit mode, and seeing them: the muscle modifier's evaluated
geometry puts faces of the "Creeper Muscle" material along exactly the muscle edges."""

import bpy
import numpy as np
import pytest


@pytest.fixture
def muscles(ext):
    """The muscle edges, as the extension reads them (in edit mode too)."""
    model_from_object = ext("operators.mesh_model").model_from_object
    return lambda obj: set(np.flatnonzero(model_from_object(obj)[0].muscle).tolist())


def select_edges(obj, edges):
    bpy.ops.object.mode_set(mode='OBJECT')
    for e in obj.data.edges:
        e.select = e.index in edges
    for v in obj.data.vertices:
        v.select = any(v.index in obj.data.edges[k].vertices for k in edges)
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_mode(type='EDGE')


def tube_extent(obj):
    """Bounding boxes (min, max) of the evaluated faces that carry the muscle material."""
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    try:
        slots = [m.name if m else None for m in mesh.materials]
        faces = [p for p in mesh.polygons if slots and slots[p.material_index] == "Creeper Muscle"]
        points = np.array([mesh.vertices[i].co[:] for p in faces for i in p.vertices])
        return len(faces), points
    finally:
        evaluated.to_mesh_clear()


def test_mark_and_clear_muscle_change_only_the_selected_edges(walker, muscles):
    obj = walker()
    bpy.ops.object.mode_set(mode='EDIT')
    select_edges(obj, {0, 3})
    assert bpy.ops.creeper.mark_muscle() == {'FINISHED'}
    assert obj.mode == 'EDIT'
    assert muscles(obj) == {0, 3, 5, 6}
    select_edges(obj, {3, 5})
    assert bpy.ops.creeper.clear_muscle() == {'FINISHED'}
    assert muscles(obj) == {0, 6}


def test_marking_needs_a_selection(walker, muscles):
    obj = walker()
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='DESELECT')
    assert bpy.ops.creeper.mark_muscle() == {'CANCELLED'}
    assert muscles(obj) == {5, 6}


@pytest.mark.parametrize("data_type, domain", [('FLOAT', 'EDGE'), ('BOOLEAN', 'POINT')])
def test_a_muscle_attribute_of_another_kind_is_named_and_kept(make_mesh, data_type, domain):
    """As a Spreadsheet edit or a Store Named Attribute node can leave it."""
    obj = make_mesh("odd", [(0, 1), (0.4, 1), (0.2, 0)], [(0, 1), (1, 2), (2, 0)])
    obj.data.attributes.new("creeper_muscle", data_type, domain)
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='SELECT')
    with pytest.raises(RuntimeError, match=f"odd: attribute creeper_muscle is {data_type.lower()} "
                                           f"on the {domain.lower()} domain; Creeper needs "
                                           "boolean on edge"):
        bpy.ops.creeper.mark_muscle()
    assert obj.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')
    attribute = obj.data.attributes["creeper_muscle"]
    assert (attribute.data_type, attribute.domain) == (data_type, domain)


def test_mark_muscle_only_in_edit_mode(walker):
    walker()
    assert not bpy.ops.creeper.mark_muscle.poll()
    with pytest.raises(RuntimeError, match="context is incorrect"):
        bpy.ops.creeper.mark_muscle()


def test_muscles_are_drawn_along_the_muscle_edges_in_edit_mode(make_mesh):
    obj = make_mesh("arm", [(0, 0), (1, 0), (1, 1), (3, 1)], [(0, 1), (1, 2), (2, 3)])
    bpy.ops.object.mode_set(mode='EDIT')
    select_edges(obj, {2})
    bpy.ops.creeper.mark_muscle()
    faces, points = tube_extent(obj)
    assert faces > 0
    # The tube follows edge 2 from (1, 1) to (3, 1) in the XZ plane, thinly.
    assert points[:, 0].min() == pytest.approx(1, abs=0.05)
    assert points[:, 0].max() == pytest.approx(3, abs=0.05)
    assert np.all(np.abs(points[:, 2] - 1) < 0.1)

    select_edges(obj, {0, 1})
    bpy.ops.creeper.mark_muscle()
    more, points = tube_extent(obj)
    assert more == 3 * faces
    assert points[:, 0].min() == pytest.approx(0, abs=0.05)

    select_edges(obj, {0, 1, 2})
    bpy.ops.creeper.clear_muscle()
    assert tube_extent(obj)[0] == 0
    bpy.ops.object.mode_set(mode='OBJECT')
    assert tube_extent(obj)[0] == 0
    assert len(obj.data.polygons) == 0


def test_bundled_creature_shows_its_muscles(ext):
    bpy.ops.creeper.add_model(model="biped")
    obj = bpy.context.active_object
    model, _ = ext("creeper_addon.model").read_model(
        dict(ext("operators.creatures").bundled_models())["biped"])
    faces, _ = tube_extent(obj)
    assert faces > 0 and faces % model.n_muscles == 0
    assert not obj.modifiers["Creeper Muscles"].show_render


def test_marking_muscles_is_undoable(muscles):
    bpy.ops.creeper.add_model(model="biped")
    obj = bpy.context.active_object
    before = muscles(obj)
    # Scripts do not push undo steps for the steps a user's clicks would have made.
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.ed.undo_push(message="edit")
    bpy.ops.mesh.select_all(action='SELECT')
    bpy.ops.ed.undo_push(message="select all")
    bpy.ops.creeper.mark_muscle()
    assert muscles(obj) == set(range(len(obj.data.edges)))
    bpy.ops.ed.undo()
    assert muscles(bpy.data.objects["biped"]) == before

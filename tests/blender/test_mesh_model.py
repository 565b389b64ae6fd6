"""A mesh as a creature: the mapping to the engine's model, and what check_model and the other
operators do with meshes that are not creatures."""

import os
import re
import time

import bpy
import numpy as np
import pytest



@pytest.fixture
def mesh_model(ext):
    return ext("operators.mesh_model")


def selected(obj):
    mesh = obj.data
    return ({v.index for v in mesh.vertices if v.select}, {e.index for e in mesh.edges if e.select})


def test_vertices_are_points_and_edges_are_lines_in_order(make_mesh, mesh_model):
    obj = make_mesh("crab", [(0, 1), (1, 1), (0.5, 0), (2, 0.5)],
                    [(0, 1), (1, 2), (2, 0), (1, 3)], muscles=[1], masses=[1, 2, 0.5, 1],
                    fixed=[3])
    model, warnings = mesh_model.model_from_object(obj)
    assert warnings == []
    assert model.name == "crab"
    np.testing.assert_array_equal(model.points, [[0, 1], [1, 1], [0.5, 0], [2, 0.5]])
    np.testing.assert_array_equal(model.lines, [[0, 1], [1, 2], [2, 0], [1, 3]])
    np.testing.assert_array_equal(model.muscle, [False, True, False, False])
    np.testing.assert_array_equal(model.mass, [1, 2, 0.5, np.inf])


def test_object_transform_is_ignored_and_faces_contribute_edges(make_mesh, mesh_model):
    obj = make_mesh("box", [(0, 0), (1, 0), (1, 1), (0, 1)], faces=[(0, 1, 2, 3)])
    obj.location = (5, 5, 5)
    obj.rotation_euler = (0.3, 0.2, 0.1)
    model, warnings = mesh_model.model_from_object(obj)
    assert model.n_lines == 4 and model.n_points == 4
    assert model.points.min() == 0 and model.points.max() == 1
    assert any("no muscles" in w for w in warnings)


def test_mesh_not_flat_in_local_xz_is_projected_with_a_warning(make_mesh, mesh_model):
    obj = make_mesh("bent", [(0, 0, 0), (1, 0.5, 0), (0, 0, 1)], [(0, 1), (1, 2), (2, 0)],
                    muscles=[0])
    model, warnings = mesh_model.model_from_object(obj)
    np.testing.assert_array_equal(model.points, [[0, 0], [1, 0], [0, 1]])
    assert len(warnings) == 1 and "not flat" in warnings[0] and "bent" in warnings[0]


def test_a_creature_the_projection_breaks_is_refused_naming_the_projection(make_mesh,
                                                                          mesh_model):
    """Drawn in the side view, two vertices fall on one point of the front plane."""
    obj = make_mesh("sideview", [(0, 0, 0), (0, 1, 0), (0, 0, 1)], [(0, 1), (1, 2), (2, 0)],
                    muscles=[0])
    with pytest.raises(mesh_model.MeshModelError,
                       match=r"sideview: edge 0 between vertices 0 and 1 has zero length \(the "
                             r"mesh is not flat in its local XZ plane .* projected onto that"):
        mesh_model.model_from_object(obj)


def test_modifiers_the_simulation_leaves_out_are_named_in_a_warning(make_mesh, mesh_model,
                                                                  ext):
    obj = make_mesh("mirrored", [(0, 0), (1, 0), (0, 1)], [(0, 1), (1, 2), (2, 0)], muscles=[0])
    ext("operators.muscle_view").ensure_muscle_view(obj)
    obj.modifiers.new("Creeper Bake", 'ARMATURE')
    assert not [w for w in mesh_model.model_from_object(obj)[1] if "modifier" in w]
    obj.modifiers.new("Mirror", 'MIRROR')
    obj.modifiers.new("Smooth", 'SUBSURF').show_viewport = False
    hidden = obj.modifiers.new("Off", 'SOLIDIFY')
    hidden.show_viewport = hidden.show_render = False
    assert ("mirrored: warning: Creeper simulates the mesh as drawn, without its modifiers "
            "Mirror, Smooth") in mesh_model.model_from_object(obj)[1]


def test_a_scene_in_centimetres_is_read_in_metres(make_mesh, mesh_model):
    """The engine works in metres: a figure 45 units tall in a scene whose unit is a centimetre
    is 0.45 m tall; with no unit system Blender ignores the unit scale, and so does Creeper."""
    units = bpy.context.scene.unit_settings
    units.system, units.scale_length = 'METRIC', 0.01
    obj = make_mesh("small", [(0, 0), (10, 0), (5, 45)], [(0, 1), (1, 2), (2, 0)], muscles=[0])
    model, warnings = mesh_model.model_from_object(obj)
    assert np.ptp(model.points[:, 1]) == pytest.approx(0.45) and warnings == []
    units.system = 'NONE'
    assert np.ptp(mesh_model.model_from_object(obj)[0].points[:, 1]) == 45.0


def test_edit_mode_geometry_is_read_without_leaving_edit_mode(make_mesh, mesh_model):
    import bmesh
    obj = make_mesh("grow", [(0, 0), (1, 0)], [(0, 1)])
    bpy.ops.object.mode_set(mode='EDIT')
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    first = bm.verts[0]
    bm.edges.new((first, bm.verts.new((0.5, 0.0, 1.0))))
    bmesh.update_edit_mesh(obj.data)
    model, _ = mesh_model.model_from_object(obj)
    assert obj.mode == 'EDIT'
    assert model.n_points == 3 and model.n_lines == 2


def test_check_model_reports_a_valid_creature(walker, capfd):
    walker()
    assert bpy.ops.creeper.check_model() == {'FINISHED'}
    assert "OK, walker: 5 vertices, 7 edges, 2 muscles" in capfd.readouterr().out


def test_check_model_on_another_kind_of_object_says_what_to_select():
    bpy.ops.object.camera_add()
    with pytest.raises(RuntimeError, match="Select the creature's mesh"):
        bpy.ops.creeper.check_model()


BAD_MESHES = {
    # name: (vertices, edges, the message, the vertices and edges check_model selects)
    "empty": ([], [], "the mesh has no vertices", set(), set()),
    "single vertex": ([(0, 0)], [], "the mesh has no edges", set(), set()),
    "no edges": ([(0, 0), (1, 0), (0, 1)], [], "the mesh has no edges", set(), set()),
    "loose vertex": ([(0, 0), (1, 0), (0, 1), (3, 3)], [(0, 1), (1, 2), (2, 0)],
                     "the mesh is in 2 disconnected pieces; vertices 3 are not connected to vertex 0", {3}, set()),
    "zero-length edge": ([(0, 0), (1, 0), (1, 0)], [(0, 1), (1, 2)],
                         "edge 1 between vertices 1 and 2 has zero length", {1, 2}, {1}),
    "two pieces": ([(0, 0), (1, 0), (5, 0), (6, 0)], [(0, 1), (2, 3)],
                   "the mesh is in 2 disconnected pieces; vertices 2, 3 are not connected to "
                   "vertex 0",
                   {2, 3}, set()),
}


@pytest.mark.parametrize("name", list(BAD_MESHES))
def test_check_model_names_and_selects_the_problem(make_mesh, mesh_state, name):
    vertices, edges, message, bad_vertices, bad_edges = BAD_MESHES[name]
    obj = make_mesh("bad", vertices, edges)
    before = mesh_state(obj)
    with pytest.raises(RuntimeError, match=re.escape(f"bad: {message}")):
        bpy.ops.creeper.check_model()
    assert mesh_state(obj) == before
    if bad_vertices or bad_edges:
        assert selected(obj) == (bad_vertices | {v for e in bad_edges for v in edges[e]},
                                 bad_edges)


@pytest.mark.parametrize("name", list(BAD_MESHES))
def test_other_operators_refuse_a_bad_mesh_with_the_same_message(make_mesh, mesh_state, name,
                                                                 tmp_path):
    vertices, edges, message, _, _ = BAD_MESHES[name]
    obj = make_mesh("bad", vertices, edges)
    before = mesh_state(obj)
    target = tmp_path / "bad.txt"
    for call in (lambda: bpy.ops.export_scene.creeper_model(filepath=str(target)),
                 lambda: bpy.ops.creeper.evolve(),
                 lambda: bpy.ops.creeper.evolve(resume=True)):
        with pytest.raises(RuntimeError, match=re.escape(f"bad: {message}")):
            call()
        assert mesh_state(obj) == before
    assert not target.exists()
    assert os.listdir(tmp_path) == []


def test_check_model_selects_in_edit_mode(make_mesh):
    obj = make_mesh("bad", [(0, 0), (1, 0), (1, 0)], [(0, 1), (1, 2)])
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='SELECT')
    with pytest.raises(RuntimeError, match="zero length"):
        bpy.ops.creeper.check_model()
    assert obj.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')
    assert selected(obj) == ({1, 2}, {1})


def test_an_attribute_of_the_wrong_kind_is_named(make_mesh):
    obj = make_mesh("odd", [(0, 0), (1, 0), (0, 1)], [(0, 1), (1, 2), (2, 0)])
    obj.data.attributes.new("creeper_muscle", 'INT', 'EDGE')
    with pytest.raises(RuntimeError, match="odd: attribute creeper_muscle is int on the edge "
                                           "domain; Creeper needs boolean on edge"):
        bpy.ops.creeper.check_model()


def test_non_positive_mass_is_an_error_naming_the_vertex(make_mesh):
    make_mesh("light", [(0, 0), (1, 0), (0, 1)], [(0, 1), (1, 2), (2, 0)], masses=[1, -0.5, 1])
    with pytest.raises(RuntimeError, match="light: vertex 1 has mass -0.5"):
        bpy.ops.creeper.check_model()


def _join_with_edge(obj, a, b):
    """Select vertices a and b of obj and join them with an edge (F in edit mode)."""
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_mode(type='VERT')
    bpy.ops.mesh.select_all(action='DESELECT')
    bpy.ops.object.mode_set(mode='OBJECT')
    obj.data.vertices[a].select = obj.data.vertices[b].select = True
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.edge_face_add()
    bpy.ops.object.mode_set(mode='OBJECT')


def test_edges_and_vertices_added_to_a_creature_get_the_default_mass_and_rigidity(
        make_mesh, mesh_model):
    """A bundled creature has mass and rigidity attributes; Blender gives an edge drawn with F,
    or the vertices of a mesh joined in with Ctrl+J, a 0 in them."""
    bpy.ops.creeper.add_model(model="biped")
    obj = bpy.context.active_object
    drawn, _ = mesh_model.model_from_object(obj)
    make_mesh("brace", [(0.1, 0.9), (0.3, 0.9)], [(0, 1)])
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    assert bpy.ops.object.join() == {'FINISHED'}
    p = drawn.n_points
    _join_with_edge(obj, p, 0)
    _join_with_edge(obj, p + 1, 1)
    _join_with_edge(obj, 3, 5)
    assert bpy.ops.creeper.check_model() == {'FINISHED'}
    model, _ = mesh_model.model_from_object(obj)
    assert model.n_points == p + 2 and model.n_lines == drawn.n_lines + 4
    np.testing.assert_array_equal(model.mass[:p], drawn.mass)
    np.testing.assert_array_equal(model.mass[p:], [1.0, 1.0])
    np.testing.assert_array_equal(model.rigidity[:drawn.n_lines], drawn.rigidity)
    np.testing.assert_array_equal(model.rigidity[drawn.n_lines:],
                                  mesh_model.engine_model.DEFAULT_RIGIDITY)


def _chain(n):
    """n vertices in a zig-zag chain with every third vertex braced: one connected piece."""
    vertices = [(0.01 * i, 0.02 * (i % 2)) for i in range(n)]
    edges = [(i, i + 1) for i in range(n - 1)] + [(i, i + 2) for i in range(0, n - 2, 3)]
    return vertices, edges


def test_five_thousand_vertices_check_quickly(make_mesh, capfd):
    vertices, edges = _chain(5000)
    make_mesh("big", vertices, edges, muscles=range(0, len(edges), 7))
    start = time.perf_counter()
    assert bpy.ops.creeper.check_model() == {'FINISHED'}
    assert time.perf_counter() - start < 3.0
    assert "big: 5000 vertices" in capfd.readouterr().out


def test_five_thousand_vertices_with_a_stray_piece(make_mesh):
    vertices, edges = _chain(5000)
    vertices += [(100, 0), (101, 0)]
    edges += [(5000, 5001)]
    obj = make_mesh("big", vertices, edges)
    with pytest.raises(RuntimeError, match="vertices 5000, 5001 are not connected"):
        bpy.ops.creeper.check_model()
    assert selected(obj) == ({5000, 5001}, set())


def test_five_thousand_vertices_export_import_and_mark_quickly(make_mesh, ext, tmp_path):
    vertices, edges = _chain(5000)
    obj = make_mesh("big", vertices, edges)
    start = time.perf_counter()
    bpy.ops.object.mode_set(mode='EDIT')
    bpy.ops.mesh.select_all(action='SELECT')
    assert bpy.ops.creeper.mark_muscle() == {'FINISHED'}
    bpy.ops.object.mode_set(mode='OBJECT')
    path = tmp_path / "big.txt"
    assert bpy.ops.export_scene.creeper_model(filepath=str(path)) == {'FINISHED'}
    assert bpy.ops.import_scene.creeper_model(filepath=str(path)) == {'FINISHED'}
    assert time.perf_counter() - start < 5.0
    engine = ext("creeper_addon.model")
    exported, _ = engine.read_model(path)
    assert exported.n_points == 5000 and exported.n_muscles == len(edges)
    again, _ = ext("operators.mesh_model").model_from_object(bpy.context.active_object)
    assert bpy.context.active_object is not obj and again == exported

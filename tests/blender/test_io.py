"""Creatures in and out: Add > Creeper, File > Import / Export of the model text format."""

import os

import bpy
import numpy as np
import pytest

HAND_WRITTEN = """\
# every feature of the format
name pendulum rig
point 0.0 2.0 fixed
point 0.5 1.25
point 1.0 1.5 2.5
point -0.125 0.75 0.3
line 0 1
muscle 1 2 0.8
line 2 0
muscle 1 3
line 3 0 0.25
"""


@pytest.fixture
def engine(ext):
    return ext("creeper_addon.model")


@pytest.fixture
def bundled(ext):
    return ext("operators.creatures").bundled_models()


def test_every_bundled_creature_is_in_the_add_menu_and_adds_with_its_muscles(bundled, engine,
                                                                            capfd):
    assert "biped" in dict(bundled)
    for stem, path in bundled:
        model, _ = engine.read_model(path)
        assert bpy.ops.creeper.add_model(model=stem) == {'FINISHED'}
        obj = bpy.context.active_object
        assert obj.name.startswith(model.name) and obj.select_get()
        muscle = obj.data.attributes["creeper_muscle"]
        assert sum(d.value for d in muscle.data) == model.n_muscles
        assert bpy.ops.creeper.check_model() == {'FINISHED'}
    assert len(bpy.data.objects) == len(bundled)


def test_add_model_is_placed_at_the_3d_cursor():
    bpy.context.scene.cursor.location = (2.0, 0.0, 1.0)
    bpy.ops.creeper.add_model(model="biped")
    assert tuple(bpy.context.active_object.location) == (2.0, 0.0, 1.0)


@pytest.mark.parametrize("source", ["hand-written", "bundled"])
def test_import_export_round_trip_is_exact(tmp_path, engine, bundled, source):
    if source == "bundled":
        paths = [p for _, p in bundled]
    else:
        paths = [tmp_path / "pendulum.txt"]
        paths[0].write_text(HAND_WRITTEN)
    for path in paths:
        original, _ = engine.read_model(path)
        assert bpy.ops.import_scene.creeper_model(filepath=str(path)) == {'FINISHED'}
        out = tmp_path / ("out-" + os.path.basename(path))
        assert bpy.ops.export_scene.creeper_model(filepath=str(out)) == {'FINISHED'}
        assert out.read_text() == engine.format_model(original)
        again, _ = engine.read_model(out)
        assert again == original


def test_import_of_fixed_points_masses_and_rigidity(tmp_path):
    path = tmp_path / "pendulum.txt"
    path.write_text(HAND_WRITTEN)
    bpy.ops.import_scene.creeper_model(filepath=str(path))
    obj = bpy.context.active_object
    attrs = obj.data.attributes
    assert obj.name == "pendulum rig" and obj.creeper.model_name == "pendulum rig"
    assert [d.value for d in attrs["creeper_fixed"].data] == [True, False, False, False]
    np.testing.assert_allclose([d.value for d in attrs["creeper_mass"].data], [1, 1, 2.5, 0.3])
    np.testing.assert_allclose([d.value for d in attrs["creeper_rigidity"].data],
                               [0.5, 0.8, 0.5, 0.5, 0.25])
    assert [tuple(v.co) for v in obj.data.vertices][1] == (0.5, 0.0, 1.25)


def test_edited_creature_exports_its_edits(tmp_path, engine):
    path = tmp_path / "pendulum.txt"
    path.write_text(HAND_WRITTEN)
    bpy.ops.import_scene.creeper_model(filepath=str(path))
    obj = bpy.context.active_object
    obj.data.vertices[3].co = (-0.25, 0.0, 0.5)
    out = tmp_path / "edited.txt"
    bpy.ops.export_scene.creeper_model(filepath=str(out))
    model, _ = engine.read_model(out)
    np.testing.assert_array_equal(model.points[3], [-0.25, 0.5])


def test_an_object_name_the_format_cannot_hold_is_written_as_it_can(walker, tmp_path, engine):
    """'#' starts a comment in the model format, and names are words."""
    walker("walker  #2 ")
    out = tmp_path / "walker.txt"
    assert bpy.ops.export_scene.creeper_model(filepath=str(out)) == {'FINISHED'}
    assert engine.read_model(out)[0].name == "walker No. 2"


@pytest.mark.parametrize("text, message", [
    ("name x\npoint 0 0\npoint 1 0\nbone 0 1\n", "bad.txt:4: unknown keyword 'bone'"),
    ("point 0 0\npoint 1 0\nline 0 5\n", "bad.txt:3: line 0 refers to point 5"),
    ("point 0 0\npoint one 0\n", "bad.txt:2: x 'one' is not a number"),
    ("", "bad.txt:1: the model has no points"),
])
def test_import_of_a_bad_file_names_file_and_line_and_adds_nothing(tmp_path, text, message):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.import_scene.creeper_model(filepath=str(path))
    assert len(bpy.data.objects) == 0 and len(bpy.data.meshes) == 0


def test_import_of_a_missing_file(tmp_path):
    with pytest.raises(RuntimeError, match="cannot read model"):
        bpy.ops.import_scene.creeper_model(filepath=str(tmp_path / "missing.txt"))
    assert len(bpy.data.objects) == 0


def test_export_into_a_missing_folder_is_reported(walker, tmp_path):
    walker()
    target = tmp_path / "no" / "such" / "walker.txt"
    with pytest.raises(RuntimeError, match="cannot write"):
        bpy.ops.export_scene.creeper_model(filepath=str(target))
    assert not (tmp_path / "no").exists()


def test_export_does_not_touch_an_existing_file_when_the_mesh_is_bad(make_mesh, tmp_path):
    target = tmp_path / "keep.txt"
    target.write_text("precious\n")
    make_mesh("broken", [(0, 0), (1, 0)], [])
    with pytest.raises(RuntimeError, match="broken: the mesh has no edges"):
        bpy.ops.export_scene.creeper_model(filepath=str(target))
    assert target.read_text() == "precious\n"
    assert os.listdir(tmp_path) == ["keep.txt"]

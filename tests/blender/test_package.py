"""The extension as a package: Blender's validator accepts it, the .zip holds what ships and
nothing else, and it can be disabled and enabled again without leftovers or errors."""

import importlib
import importlib.util
import os
import subprocess
import sys
import zipfile

import bpy
import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_blenders_validator_accepts_the_manifest():
    result = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "build_extension.py"),
                             "--validate-only"], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_zip_ships_the_engine_the_blender_side_and_the_creatures_only(extension_zip):
    names = zipfile.ZipFile(extension_zip).namelist()
    for shipped in ("blender_manifest.toml", "__init__.py", "creeper_addon/model.py",
                    "creeper_addon/evolve.py", "operators/mesh_model.py", "ui/panels.py",
                    "properties/creature.py", "pyproject.toml",
                    "models/biped.txt"):
        assert shipped in names
    for name in names:
        top = name.split("/")[0]
        assert top in {"blender_manifest.toml", "__init__.py", "LICENSE", "README.md",
                       "pyproject.toml", "creeper_addon", "operators", "properties", "ui",
                       "models"}, name
        assert "__pycache__" not in name and not name.endswith(".pyc")


def _our_classes():
    return sorted(name for name in dir(bpy.types) if name.startswith(("CREEPER_", "creeper_")))


def _ours(functions, package):
    return [f for f in functions if getattr(f, "__module__", "").startswith(package)]


def _leftovers(package):
    """Everything of ours still attached to Blender: handlers and menu entries."""
    found = []
    for name in ("load_pre", "load_post", "save_pre", "save_post", "depsgraph_update_post",
                 "frame_change_post"):
        found += _ours(getattr(bpy.app.handlers, name), package)
    for menu in ("VIEW3D_MT_add", "VIEW3D_MT_edit_mesh_edges", "TOPBAR_MT_file_import",
                 "TOPBAR_MT_file_export", "STATUSBAR_HT_header", "VIEW3D_MT_object"):
        found += _ours(getattr(getattr(bpy.types, menu).draw, "_draw_funcs", ()), package)
    return found


def test_disable_and_enable_again_leave_nothing_behind(installed, capfd):
    classes = _our_classes()
    assert "CREEPER_OT_evolve" in classes and "CREEPER_PT_evolve" in classes
    assert _leftovers(installed)

    bpy.ops.preferences.addon_disable(module=installed)
    assert _our_classes() == []
    assert _leftovers(installed) == []
    assert not hasattr(bpy.types.Object, "creeper")
    assert installed not in bpy.context.preferences.addons

    bpy.ops.preferences.addon_enable(module=installed)
    assert _our_classes() == classes
    assert bpy.ops.creeper.add_model(model="biped") == {'FINISHED'}
    assert bpy.ops.creeper.check_model() == {'FINISHED'}
    assert bpy.context.active_object.creeper.population == 50
    output = capfd.readouterr()
    assert "Traceback" not in output.out + output.err
    assert "Error" not in output.out + output.err


def test_run_folders_fall_back_to_blenders_user_data_outside_an_extension(tmp_path):
    """Loaded as a plain package (not through an extension repository) there is no extension
    user folder; runs then go to Blender's user data folder."""
    sys.dont_write_bytecode = True
    try:
        spec = importlib.util.spec_from_file_location(
            "creeper_plain", os.path.join(ROOT, "__init__.py"), submodule_search_locations=[ROOT])
        module = importlib.util.module_from_spec(spec)
        sys.modules["creeper_plain"] = module
        spec.loader.exec_module(module)
        setup = importlib.import_module("creeper_plain.operators.run_setup")
    finally:
        sys.dont_write_bytecode = False
    root = setup.runs_root()
    assert os.path.isdir(root)
    expected = os.path.join(os.environ["BLENDER_USER_RESOURCES"], "datafiles", "creeper", "runs")
    assert os.path.samefile(root, expected)


def test_the_extension_has_its_own_user_folder_for_runs(ext, installed):
    root = ext("operators.run_setup").runs_root()
    assert os.path.samefile(root, bpy.utils.extension_path_user(installed, path="runs"))
    extension_dir = os.path.dirname(importlib.import_module(installed).__file__)
    assert not os.path.realpath(root).startswith(os.path.realpath(extension_dir) + os.sep)


def test_disabling_during_a_preview_puts_the_creature_back(installed, walker):
    """Blender frees a running modal operator of a class it unregisters without cancelling it."""
    checks = importlib.import_module(f"{installed}.operators.checks")
    preview = importlib.import_module(f"{installed}.operators.preview")
    obj = walker()
    drawn = [tuple(v.co) for v in obj.data.vertices]
    frames = np.array([[[x + 0.3, z + 0.1] for x, _, z in drawn]])
    checks.previews[obj.session_uid] = preview._Session(obj, frames, np.array([[-5.0, 0.0],
                                                                              [5.0, 0.0]]), 1.0)
    checks.previews[obj.session_uid].show(0)
    assert [tuple(v.co) for v in obj.data.vertices] != drawn
    objects = sorted(bpy.data.objects.keys())
    bpy.ops.preferences.addon_disable(module=installed)
    try:
        assert [tuple(v.co) for v in obj.data.vertices] == drawn
        assert len(bpy.data.objects) == len(objects) - 1, "the preview's ground is gone"
        assert not checks.previews
    finally:
        bpy.ops.preferences.addon_enable(module=installed)

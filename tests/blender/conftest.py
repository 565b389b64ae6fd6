"""Blender tests: real Blender through the bpy package from PyPI.

The extension is built from this tree with Blender's own blender_ext.py (tools/build_extension.py),
installed from the .zip into the "user_default" repository and enabled, the way a user installs it.
Blender's user folders point to a temporary folder, so the tester's own Blender setup is never
touched and every session starts clean. Without bpy these tests are not collected.
"""

import importlib
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
USER_RESOURCES = tempfile.mkdtemp(prefix="creeper-blender-user-")
# Read by Blender when bpy is imported, so it must be set first.
os.environ["BLENDER_USER_RESOURCES"] = USER_RESOURCES

try:
    import bpy
except ImportError:
    bpy = None
    collect_ignore_glob = ["test_*.py"]

import pytest

sys.path.insert(0, os.path.join(ROOT, "tools"))
import build_extension  # noqa: E402

REPO = "user_default"
PACKAGE = f"bl_ext.{REPO}.creeper"


@pytest.fixture(scope="session")
def extension_zip(tmp_path_factory):
    """The extension built by Blender's own tool from this tree."""
    return build_extension.build(str(tmp_path_factory.mktemp("dist")))


@pytest.fixture(scope="session", autouse=True)
def installed(extension_zip):
    """Install and enable the extension once per session; yields its package name."""
    result = bpy.ops.extensions.package_install_files(
        filepath=extension_zip, repo=REPO, enable_on_install=True)
    assert result == {'FINISHED'}
    assert PACKAGE in bpy.context.preferences.addons
    yield PACKAGE


@pytest.fixture(scope="session", autouse=True)
def compiled_kernel(installed):
    """The installed engine's numba kernel compiled into the extension's cache once, before any
    test, as an evolution process would (numba keys its cache by the source's path, and the
    extension is installed afresh each session): the runs then load it, instead of the first
    one compiling for up to a minute under its test's deadline. Nothing where numba is absent."""
    runs = importlib.import_module(f"{installed}.operators.run_setup")
    subprocess.run([sys.executable, "-c", "import sys; sys.path.insert(0, sys.argv[1]); "
                    "from creeper_addon import backend; backend.warm_up('auto')",
                    runs.ENGINE_PARENT], check=True, timeout=600,
                   env={**os.environ, "NUMBA_CACHE_DIR": runs.numba_cache_dir()})


@pytest.fixture
def ext(installed):
    """Import a module of the installed extension: ext("operators.mesh_model")."""
    return lambda name: importlib.import_module(f"{installed}.{name}")


@pytest.fixture(autouse=True)
def fresh_file():
    """Every test starts from Blender's factory startup file, with nothing selected."""
    bpy.ops.wm.read_homefile(app_template="", use_empty=True)
    yield


def _make_mesh(name, vertices, edges=(), faces=(), muscles=(), masses=None, fixed=()):
    """A mesh object in the scene, active and selected. `vertices` are (x, z) pairs in the front
    plane (or (x, y, z) triples); muscles/fixed are edge/vertex indices."""
    mesh = bpy.data.meshes.new(name)
    co = [tuple(v) if len(v) == 3 else (v[0], 0.0, v[1]) for v in vertices]
    mesh.from_pydata(co, list(edges), list(faces))
    mesh.update()
    muscle_set = set(muscles)
    if muscle_set:
        attribute = mesh.attributes.new("creeper_muscle", 'BOOLEAN', 'EDGE')
        for k, value in enumerate(attribute.data):
            value.value = k in muscle_set
    if masses is not None:
        attribute = mesh.attributes.new("creeper_mass", 'FLOAT', 'POINT')
        attribute.data.foreach_set("value", list(masses))
    if fixed:
        attribute = mesh.attributes.new("creeper_fixed", 'BOOLEAN', 'POINT')
        for k, value in enumerate(attribute.data):
            value.value = k in set(fixed)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.collection.objects.link(obj)
    for other in bpy.context.selected_objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return obj


def _walker(name="walker"):
    """A small valid creature: a triangle body on two legs, two muscles."""
    return _make_mesh(name, [(0, 1), (0.4, 1), (0.2, 1.3), (-0.1, 0), (0.5, 0)],
                     [(0, 1), (1, 2), (2, 0), (0, 3), (1, 4), (2, 3), (2, 4)], muscles=(5, 6))


def _mesh_state(obj):
    """Everything a bad operation must leave as it was: geometry, attributes, Creeper state."""
    mesh = obj.data
    attributes = {a.name: [getattr(d, "value", None) for d in a.data]
                  for a in mesh.attributes if a.name.startswith("creeper_")}
    settings = obj.creeper
    return ([tuple(v.co) for v in mesh.vertices], [tuple(e.vertices) for e in mesh.edges],
            attributes, {p: getattr(settings, p) for p in settings.bl_rna.properties.keys()
                         if p not in {"rna_type", "graph"}},
            sorted(bpy.data.objects.keys()), sorted(bpy.data.images.keys()))


# Helpers as fixtures, since test modules cannot import this conftest by name.
@pytest.fixture
def make_mesh():
    return _make_mesh


@pytest.fixture
def walker():
    return _walker


@pytest.fixture
def mesh_state():
    return _mesh_state

"""The numba build in real Blender: `build_extension.py --with-numba`'s .zip for this platform,
installed by Blender's own install operator, puts numba and llvmlite into the extensions'
site-packages, and an evolution run through the installed extension simulates with that numba.

The test environment has numba installed itself, so the evolution would find numba even if the
bundled one were never used: here the environment's own numba and llvmlite are hidden (a
sitecustomize on PYTHONPATH lets them be imported from anywhere but this Python's site-packages),
in Blender and in the evolution process it starts. The wheels are downloaded once into the
per-user wheel cache (the test is skipped, saying so, only when the registry cannot be reached).
Blender runs in a process of its own with a user folder of its own, so this session's installed
extension is left alone; the folder has a fixed path (emptied first) because numba's compile
cache (NUMBA_CACHE_DIR) is keyed by where the compiled source lies: the ~1 minute cold compile
happens once, later runs load it.
"""

import fcntl
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import textwrap

import pytest

from creeper_addon.usercache import user_cache_dir

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import build_extension  # noqa: E402
import bundled_wheels  # noqa: E402

THIS_PLATFORM = {("linux", "x86_64"): "linux-x64", ("win32", "amd64"): "windows-x64",
                 ("darwin", "arm64"): "macos-arm64"}.get((sys.platform, platform.machine().lower()))

HIDE_OWN_NUMBA = textwrap.dedent("""\
    import importlib.machinery, os, site, sys
    _own = {os.path.realpath(p) for p in site.getsitepackages() + [site.getusersitepackages()]}
    class _NotFromOwnSitePackages:
        @staticmethod
        def find_spec(name, path=None, target=None):
            if path is not None or name not in ("numba", "llvmlite"):
                return None
            allowed = [p for p in sys.path if os.path.realpath(p or ".") not in _own]
            spec = importlib.machinery.PathFinder.find_spec(name, allowed)
            if spec is None:
                raise ModuleNotFoundError(f"No module named {name!r} (this Python's own is hidden)",
                                          name=name)
            return spec
    sys.meta_path.insert(0, _NotFromOwnSitePackages)
    """)

IN_BLENDER = textwrap.dedent("""\
    import importlib, json, os, sys
    import bpy
    import addon_utils   # importable once bpy is
    zip_path, out_path = sys.argv[1:3]
    result = {"install": sorted(bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True))}
    package = "bl_ext.user_default.creeper"
    result["enabled"] = package in bpy.context.preferences.addons
    # Blender reads the installed manifests again, as when it starts after an update (its cache
    # of them gone): it then keeps the wheels the top-level `wheels` lists, and removes the rest.
    os.remove(os.path.join(bpy.utils.user_resource('EXTENSIONS'), ".cache", "compat.dat"))
    addon_utils.extensions_refresh(ensure_wheels=True)
    site_packages = importlib.import_module(package + ".operators.run_setup").wheels_site_packages()
    result["site_packages"] = site_packages
    result["installed"] = sorted(os.listdir(site_packages)) if site_packages else []
    bpy.ops.creeper.add_model(model="biped")
    obj = bpy.context.active_object
    for name, value in dict(population=6, generations=2, seconds=1.0, workers=1, seed=3,
                            backend="numba").items():
        setattr(obj.creeper, name, value)
    result["evolve"] = sorted(bpy.ops.creeper.evolve())
    s = obj.creeper
    result.update(status=s.status, message=s.message, ran_on=s.ran_on, generation=s.generation)
    with open(os.path.join(s.run_dir, "checkpoint.json")) as handle:
        result["checkpoint_backend"] = json.load(handle)["settings"]["backend"]
    with open(out_path, "w") as handle:
        json.dump(result, handle)
    """)


@pytest.fixture(scope="module")
def numba_zip(tmp_path_factory):
    """This platform's numba .zip, built by the tool from the cached (or downloaded) wheels."""
    if THIS_PLATFORM is None:
        pytest.skip(f"no numba build for {sys.platform}/{platform.machine()}")
    try:
        versions = bundled_wheels.pins()
        wheels = [wheel for python in bundled_wheels.PYTHONS
                  for wheel in bundled_wheels.wheels_for(THIS_PLATFORM, python, versions)]
    except bundled_wheels.RegistryUnreachable as error:
        pytest.skip(f"the numba wheels are not cached and cannot be downloaded: {error}")
    (built,) = build_extension.build_with_wheels(str(tmp_path_factory.mktemp("dist")),
                                                 {THIS_PLATFORM: wheels})
    return built


@pytest.fixture(scope="module")
def hidden_numba_path(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hide-numba")
    (folder / "sitecustomize.py").write_text(HIDE_OWN_NUMBA)
    return str(folder)


def _env(**more):
    return {"NUMBA_CACHE_DIR": user_cache_dir("numba"), **os.environ, **more}


def test_the_environments_own_numba_is_hidden_from_the_test(hidden_numba_path):
    """The premise: without the bundled wheels, nothing here could simulate with numba."""
    result = subprocess.run([sys.executable, "-c", "import numba"], capture_output=True,
                            text=True, env=_env(PYTHONPATH=hidden_numba_path))
    assert result.returncode != 0 and "this Python's own is hidden" in result.stderr


def test_the_installed_numba_build_evolves_with_its_bundled_numba(numba_zip, hidden_numba_path,
                                                                  tmp_path):
    user = os.path.join(tempfile.gettempdir(), f"creeper-numba-build-{os.getuid()}-"
                                               f"py{sys.version_info[0]}{sys.version_info[1]}")
    out = tmp_path / "result.json"
    with open(user + ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)   # two suites at once would share the folder
        shutil.rmtree(user, ignore_errors=True)
        os.makedirs(user)
        try:
            done = subprocess.run(
                [sys.executable, "-c", IN_BLENDER, numba_zip, str(out)], capture_output=True,
                text=True, timeout=600, env=_env(BLENDER_USER_RESOURCES=user,
                                                 PYTHONPATH=hidden_numba_path))
        finally:
            shutil.rmtree(user, ignore_errors=True)
    output = done.stdout + done.stderr
    assert done.returncode == 0 and out.exists(), output[-6000:]
    assert "Traceback" not in output, output[-6000:]
    result = json.loads(out.read_text())
    assert result["install"] == ["FINISHED"] and result["enabled"]
    site_packages = result["site_packages"]
    assert site_packages and site_packages.startswith(os.path.join(user, "extensions", ".local"))
    versions = bundled_wheels.pins()
    for package in ("numba", "llvmlite"):
        assert package in result["installed"]
        assert f"{package}-{versions[package]}.dist-info" in result["installed"]
    assert result["evolve"] == ["FINISHED"], result["message"]
    assert result["status"] == "DONE" and result["generation"] == 2
    assert result["ran_on"] == result["checkpoint_backend"] == "numba"

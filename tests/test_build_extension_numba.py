"""tools/build_extension.py --with-numba: one .zip per platform that bundles the numba and
llvmlite wheels, byte for byte what Blender's own `build --split-platforms` makes from a manifest
that lists them, while the source manifest and the default .zip stay numpy-only. The wheels come
from pip and are kept in the per-user cache; here pip reads a local folder of small wheels (or an
address where nothing listens), so no test needs the network."""

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import build_extension  # noqa: E402
import bundled_wheels  # noqa: E402

BLENDER_EXT = build_extension.blender_ext_of_bpy()
needs_blender_ext = pytest.mark.skipif(BLENDER_EXT is None, reason="bpy (Blender's builder) not installed")
TAGS = {"linux-x64": "manylinux_2_27_x86_64.manylinux_2_28_x86_64", "windows-x64": "win_amd64"}
VERSIONS = bundled_wheels.pins()


def _members(path):
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _wheel(folder, package, python, tag):
    """A small installable wheel named as the registry names numba's and llvmlite's."""
    version, cp = VERSIONS[package], "cp" + python.replace(".", "")
    path = os.path.join(folder, f"{package}-{version}-{cp}-{cp}-{tag}.whl")
    info = f"{package}-{version}.dist-info"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr(f"{package}/__init__.py", "")
        archive.writestr(f"{info}/METADATA", f"Metadata-Version: 2.1\nName: {package}\n"
                                              f"Version: {version}\n")
        archive.writestr(f"{info}/WHEEL", "Wheel-Version: 1.0\nGenerator: test\n"
                                           f"Root-Is-Purelib: false\nTag: {cp}-{cp}-{tag}\n")
        archive.writestr(f"{info}/RECORD", "")
    return path


def _wheels(folder, platforms=TAGS):
    os.makedirs(folder, exist_ok=True)
    return {platform: [_wheel(folder, package, python, TAGS[platform])
                       for package in bundled_wheels.PACKAGES for python in bundled_wheels.PYTHONS]
            for platform in platforms}


def _tool(tmp_path, *args, **env):
    """The tool as a plain Python runs it (no bpy, so no validator), with its own user cache."""
    script = os.path.join(ROOT, "tools", "build_extension.py")
    return subprocess.run([sys.executable, "-S", script, *args], capture_output=True, text=True,
                          env={"PATH": os.environ["PATH"], "HOME": str(tmp_path),
                               "XDG_CACHE_HOME": str(tmp_path / "cache"), **env})


@needs_blender_ext
def test_each_platform_zip_is_what_blenders_split_build_makes_of_a_manifest_listing_its_wheels(tmp_path):
    wheels = _wheels(str(tmp_path / "downloaded"))
    ours = build_extension.build_with_wheels(str(tmp_path / "ours"), wheels)
    assert [os.path.basename(p) for p in ours] == ["creeper-0.1.0-linux_x64.zip",
                                                  "creeper-0.1.0-windows_x64.zip"]
    source_text = open(os.path.join(ROOT, "blender_manifest.toml")).read()
    (tmp_path / "theirs").mkdir()
    for platform, path in zip(wheels, ours):
        # Blender's builder, from a copy of the tree whose manifest lists this platform's wheels.
        source = tmp_path / platform
        for member in build_extension.files_to_ship(ROOT, build_extension.read_manifest(ROOT)):
            (source / member).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(os.path.join(ROOT, member), source / member)
        (source / "wheels").mkdir()
        listed = sorted(os.path.basename(wheel) for wheel in wheels[platform])
        for wheel in wheels[platform]:
            shutil.copy(wheel, source / "wheels")
        keys = f'platforms = ["{platform}"]\nwheels = [' + ", ".join(
            f'"./wheels/{name}"' for name in listed) + "]\n"
        (source / "blender_manifest.toml").write_text(
            source_text.replace("\n[permissions]", "\n" + keys + "\n[permissions]"))
        subprocess.run([sys.executable, BLENDER_EXT, "build", "--split-platforms", "--source-dir",
                        str(source), "--output-dir", str(tmp_path / "theirs")], check=True,
                       capture_output=True)
        theirs = _members(tmp_path / "theirs" / os.path.basename(path))
        mine = _members(path)
        manifest, their_manifest = mine.pop("blender_manifest.toml"), theirs.pop("blender_manifest.toml")
        assert mine == theirs
        assert sorted(name for name in mine if name.endswith(".whl")) == [f"wheels/{n}" for n in listed]
        assert tomllib.loads(manifest.decode()) == tomllib.loads(their_manifest.decode())
        generated = b"\n\n# BEGIN GENERATED CONTENT."
        assert manifest[manifest.index(generated):] == their_manifest[their_manifest.index(generated):]
        with zipfile.ZipFile(path) as archive:
            assert all(info.compress_type == zipfile.ZIP_STORED
                       for info in archive.infolist() if info.filename.endswith(".whl"))


def test_the_source_manifest_and_the_default_zip_stay_numpy_only(tmp_path):
    with open(os.path.join(ROOT, "blender_manifest.toml"), "rb") as handle:
        source = tomllib.load(handle)
    assert "wheels" not in source and "platforms" not in source
    result = _tool(tmp_path, "--output-dir", str(tmp_path / "dist"))
    assert result.returncode == 0, result.stderr
    default = result.stdout.strip()
    assert not [name for name in _members(default) if name.endswith(".whl")]
    assert os.path.getsize(default) < 1_000_000
    assert not os.path.exists(tmp_path / "cache" / "creeper" / "wheels"), "nothing downloaded"


def test_the_wheels_are_downloaded_once_into_the_user_cache_and_used_from_there(tmp_path):
    registry = tmp_path / "registry"
    _wheels(str(registry), platforms=["linux-x64"])
    local_registry = {"PIP_NO_INDEX": "1", "PIP_FIND_LINKS": str(registry)}
    result = _tool(tmp_path, "--with-numba", "--platforms", "linux-x64", "--output-dir",
                   str(tmp_path / "dist"), **local_registry)
    assert result.returncode == 0, result.stderr
    (built,) = result.stdout.split()
    cached = sorted(os.path.relpath(os.path.join(folder, name), tmp_path / "cache")
                    for folder, _, names in os.walk(tmp_path / "cache") for name in names)
    assert cached == sorted(os.path.join("creeper", "wheels", "linux-x64", f"py{python}", name)
                            for python in bundled_wheels.PYTHONS for name in os.listdir(registry)
                            if f"-cp{python.replace('.', '')}-" in name)
    wheels = sorted(name for name in _members(built) if name.endswith(".whl"))
    assert wheels == sorted(f"wheels/{name}" for name in os.listdir(registry))

    # The registry gone, the cache builds the same .zip again.
    shutil.rmtree(registry)
    again = _tool(tmp_path, "--with-numba", "--platforms", "linux-x64", "--output-dir",
                  str(tmp_path / "again"), **local_registry)
    assert again.returncode == 0, again.stderr
    assert _members(again.stdout.strip()).keys() == _members(built).keys()


def test_platforms_the_registry_has_no_wheels_for_are_named_and_skipped(tmp_path):
    registry = tmp_path / "registry"
    _wheels(str(registry), platforms=["linux-x64"])
    local_registry = {"PIP_NO_INDEX": "1", "PIP_FIND_LINKS": str(registry)}
    result = _tool(tmp_path, "--with-numba", "--output-dir", str(tmp_path / "dist"),
                   **local_registry)
    assert result.returncode == 0, result.stderr
    assert [os.path.basename(p) for p in result.stdout.split()] == ["creeper-0.1.0-linux_x64.zip"]
    for platform in ("windows-x64", "windows-arm64", "macos-arm64", "macos-x64"):
        assert f"note: no {platform} .zip: the registry has no numba==" in result.stderr
    assert os.listdir(tmp_path / "cache" / "creeper" / "wheels") == ["linux-x64"]

    named = _tool(tmp_path, "--with-numba", "--platforms", "windows-x64", "--output-dir",
                  str(tmp_path / "named"), **local_registry)
    assert named.returncode == 2
    assert "error: the registry has no numba==" in named.stderr and "windows-x64" in named.stderr
    assert not os.path.exists(tmp_path / "named")


def test_an_unreachable_registry_is_said_so(tmp_path):
    result = _tool(tmp_path, "--with-numba", "--platforms", "linux-x64", "--output-dir",
                   str(tmp_path / "dist"), PIP_INDEX_URL="http://127.0.0.1:9/simple",
                   PIP_RETRIES="0", PIP_FIND_LINKS="")
    assert result.returncode == 2
    assert "error: cannot reach the package registry" in result.stderr
    assert not os.path.exists(tmp_path / "dist")
    assert not [name for _, _, names in os.walk(tmp_path / "cache") for name in names]


def test_requirements_that_pin_numba_differently_are_refused(tmp_path):
    for name, version in (("requirements-blender42.txt", "0.68.1"),
                          ("requirements-blender53.txt", "0.69.0")):
        (tmp_path / name).write_text(f"numpy==2.0\nnumba=={version}\nllvmlite==0.50.0\n")
    with pytest.raises(bundled_wheels.WheelError, match="numba is pinned differently: 0.68.1 in "
                                                        "requirements-blender42.txt, 0.69.0"):
        bundled_wheels.pins(str(tmp_path))

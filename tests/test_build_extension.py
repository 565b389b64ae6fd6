"""tools/build_extension.py: the .zip builds from a plain Python, holds exactly what Blender's own
builder would put in it, and Blender's validator, when present, refuses a bad manifest before any
.zip is written."""

import os
import shutil
import subprocess
import sys
import zipfile

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import build_extension  # noqa: E402

BLENDER_EXT = build_extension.blender_ext_of_bpy()
needs_blender_ext = pytest.mark.skipif(BLENDER_EXT is None, reason="bpy (Blender's builder) not installed")


def _tool(empty_folder, *args):
    """Run the tool as a plain Python does: no site-packages (so no bpy), and a PATH of one empty
    folder (so no Blender)."""
    script = os.path.join(ROOT, "tools", "build_extension.py")
    return subprocess.run([sys.executable, "-S", script, *args], capture_output=True, text=True,
                          env={"PATH": str(empty_folder)})


def _members(path):
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _blenders_build(source, output):
    os.makedirs(output, exist_ok=True)
    subprocess.run([sys.executable, BLENDER_EXT, "build", "--source-dir", str(source),
                    "--output-dir", str(output)], check=True, capture_output=True)
    (made,) = [os.path.join(output, name) for name in os.listdir(output) if name.endswith(".zip")]
    return made


def test_a_plain_python_builds_the_zip_and_says_it_was_not_validated(tmp_path):
    (tmp_path / "bin").mkdir()
    result = _tool(tmp_path / "bin", "--output-dir", str(tmp_path / "dist"))
    assert result.returncode == 0, result.stderr
    target = tmp_path / "dist" / "creeper-0.1.0.zip"
    assert result.stdout.strip() == str(target)
    assert "not validated" in result.stderr and "bpy" in result.stderr
    assert "blender_manifest.toml" in _members(target)
    assert [p.name for p in target.parent.iterdir()] == [target.name], "no temporary left"


def test_validate_only_without_a_validator_says_what_it_needs(tmp_path):
    result = _tool(tmp_path, "--validate-only")
    assert result.returncode == 2
    assert "pip install bpy" in result.stderr and "--blender" in result.stderr


@needs_blender_ext
def test_the_zip_holds_what_blenders_own_builder_puts_in_it(tmp_path):
    ours = build_extension.build(str(tmp_path / "ours"))
    theirs = _blenders_build(ROOT, tmp_path / "theirs")
    assert _members(ours) == _members(theirs)


@needs_blender_ext
def test_exclude_patterns_read_as_blender_reads_them_on_awkward_paths(tmp_path):
    source = tmp_path / "src"
    source.mkdir()
    shutil.copy(os.path.join(ROOT, "blender_manifest.toml"), source)
    for path in ("__init__.py", "LICENSE", "notes.txt", "dist/creeper.zip", ".git/HEAD",
                 "creeper_addon/a.py", "creeper_addon/a.pyc", "creeper_addon/__pycache__/a.pyc",
                 "creeper_addon/.hidden/b.py", "creeper_addon/sub/models/c.txt", "models/x.txt",
                 "models/__pycache__", "ui/creeper_addon/d.py", "tests/models/e.txt"):
        (source / path).parent.mkdir(parents=True, exist_ok=True)
        (source / path).write_text(path)
    ours = build_extension.build(str(tmp_path / "ours"), source_dir=str(source))
    theirs = _blenders_build(source, tmp_path / "theirs")
    assert _members(ours) == _members(theirs)
    shipped = _members(ours)
    # "__pycache__/" names folders only; "/creeper_addon" keeps the top-level one only.
    assert "models/__pycache__" in shipped and "creeper_addon/__pycache__/a.pyc" not in shipped
    assert "ui/creeper_addon/d.py" in shipped and "tests/models/e.txt" not in shipped


@needs_blender_ext
def test_blenders_validator_refuses_a_bad_manifest_before_any_zip_is_written(tmp_path):
    source = tmp_path / "src"
    source.mkdir()
    manifest = open(os.path.join(ROOT, "blender_manifest.toml")).read()
    (source / "blender_manifest.toml").write_text(
        manifest.replace('tagline = "', 'tagline = "Ends with a period. ', 1).replace(
            'meshes"', 'meshes."', 1))
    (source / "__init__.py").write_text("")
    with pytest.raises(SystemExit) as stopped:
        build_extension.build(str(tmp_path / "out"), source_dir=str(source))
    assert stopped.value.code == 1
    assert not (tmp_path / "out").exists() or not os.listdir(tmp_path / "out")


def test_a_pattern_this_tool_cannot_read_is_refused_by_name(tmp_path):
    source = tmp_path / "src"
    source.mkdir()
    (source / "blender_manifest.toml").write_text(
        'id = "x"\nversion = "1.0.0"\n[build]\npaths_exclude_pattern = ["docs/**/draft"]\n')
    with pytest.raises(build_extension.BuildError, match=r"docs/\*\*/draft"):
        build_extension.files_to_ship(str(source), build_extension.read_manifest(str(source)))

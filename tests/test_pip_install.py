"""The engine as a package: `pip install .` from a checkout, or from the built extension's folder,
gives a `creeper` command that works as `python -m creeper_addon` does, with the version the
Blender extension has."""

import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import venv
import zipfile

import pytest

import creeper_addon

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tools"))
import build_extension  # noqa: E402


def test_the_package_and_the_extension_have_one_version():
    with open(os.path.join(ROOT, "blender_manifest.toml"), "rb") as f:
        manifest = tomllib.load(f)
    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        project = tomllib.load(f)
    assert manifest["version"] == creeper_addon.__version__
    assert project["tool"]["setuptools"]["dynamic"]["version"] == {
        "attr": "creeper_addon.__version__"}


def _checkout_copy(tmp_path) -> str:
    """The checkout's files without venvs and build output: pip builds in the source folder,
    which must not leave build/ and *.egg-info in the checkout the suite runs from."""
    copy = tmp_path / "checkout"
    shutil.copytree(ROOT, copy, ignore=shutil.ignore_patterns(
        ".venv*", ".git", "build", "dist", "out", "*.egg-info", "__pycache__", ".pytest_cache"))
    return str(copy)


def _fresh_venv(tmp_path) -> str:
    """A new venv that sees this one's packages (numpy, the build backend) through a .pth file,
    so that the install needs nothing from a registry and checks our package alone."""
    where = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(where)
    python = os.path.join(where, "bin", "python")
    purelib = subprocess.run([python, "-c", "import sysconfig; print(sysconfig.get_path("
                              "'purelib'))"], capture_output=True, text=True, check=True)
    with open(os.path.join(purelib.stdout.strip(), "parent.pth"), "w") as f:
        f.write(sysconfig.get_path("purelib") + "\n")
    return python


def _extension_folder(tmp_path) -> str:
    """The built extension's files, as Blender unpacks its .zip into the extensions folder."""
    folder = tmp_path / "extension"
    with zipfile.ZipFile(build_extension.build(str(tmp_path / "dist"))) as zipped:
        zipped.extractall(folder)
    return str(folder)


@pytest.mark.parametrize("source", [_checkout_copy, _extension_folder],
                         ids=["checkout", "extension"])
def test_pip_install_gives_a_creeper_command_that_validates_a_model(tmp_path, source):
    python = _fresh_venv(tmp_path)
    install = subprocess.run(
        [sys.executable, "-m", "pip", "--python", python, "install", "--quiet",
         "--disable-pip-version-check", "--no-deps", "--no-build-isolation",
         source(tmp_path)], capture_output=True, text=True)
    assert install.returncode == 0, install.stdout + install.stderr
    creeper = os.path.join(os.path.dirname(python), "creeper")
    # Run from elsewhere: the command must find the installed engine, not a checkout's.
    result = subprocess.run([creeper, "validate", os.path.join(ROOT, "models", "biped.txt")],
                            capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "biped" in result.stdout
    where = subprocess.run([python, "-c", "import creeper_addon; print(creeper_addon.__file__)"],
                           capture_output=True, text=True, cwd=tmp_path)
    assert where.stdout.startswith(str(tmp_path / "venv")), where.stdout + where.stderr
    bad = subprocess.run([creeper, "validate", str(tmp_path / "missing.txt")],
                         capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1, bad.stderr

"""The numba and llvmlite wheels that `build_extension.py --with-numba` bundles: which platforms
and Pythons they are for, the pins they come at, and pip downloads kept in a per-user cache.

Stdlib only, like build_extension.py. The wheels are pip's own downloads, unmodified:

    pip download --only-binary=:all: --no-deps --platform TAG --python-version 3.11 numba==V llvmlite==W

for each Python that Blender 4.2+ ships (3.11 up to Blender 4.5, 3.13 from 5.0). The pins are the
requirements files' (requirements-blender42.txt and -53.txt, which must agree). Downloads go to
<user cache>/creeper/wheels/<platform>/py<version>/ (~/.cache on Linux, honouring
$XDG_CACHE_HOME; ~/Library/Caches on macOS; %LOCALAPPDATA% on Windows), never into the
repository, and are used from there on without asking the registry again.
"""

from __future__ import annotations

import glob
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The engine's own answer to where the user's cache is, loaded without the engine (numpy).
_spec = importlib.util.spec_from_file_location(
    "creeper_usercache", os.path.join(ROOT, "creeper_addon", "usercache.py"))
_usercache = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_usercache)
REQUIREMENTS = ("requirements-blender42.txt", "requirements-blender53.txt")
PACKAGES = ("numba", "llvmlite")
PYTHONS = ("3.11", "3.13")
"""Blender 4.2 to 4.5 ship Python 3.11, Blender 5.x Python 3.13."""

PLATFORMS = {
    "linux-x64": "manylinux_2_28_x86_64",   # Blender 4.2+ needs glibc 2.28
    "windows-x64": "win_amd64",
    "windows-arm64": "win_arm64",
    "macos-arm64": "macosx_12_0_arm64",     # numba's macOS wheels are for macOS 12 and newer
    "macos-x64": "macosx_12_0_x86_64",
}
"""Blender's platforms, each with the pip platform tag whose wheels (and older ones) fit it."""


class WheelError(Exception):
    """Wheels that cannot be had; str() says which and why."""


class NoWheels(WheelError):
    """The registry has no wheel of a pin for a platform and Python."""


class RegistryUnreachable(WheelError):
    """pip could not reach the package registry (and the cache does not have the wheels)."""


def pins(root: str = ROOT) -> dict[str, str]:
    """{"numba": "0.68.1", "llvmlite": "0.50.0"} from the requirements files, which must agree."""
    found: dict[str, dict[str, str]] = {}
    for name in REQUIREMENTS:
        path = os.path.join(root, name)
        try:
            with open(path, encoding="utf-8") as handle:
                lines = handle.read().splitlines()
        except OSError as error:
            raise WheelError(f"{path}: {error.strerror or error}") from None
        for line in lines:
            match = re.fullmatch(r"\s*([A-Za-z0-9_.-]+)\s*==\s*([^\s#;]+).*", line)
            if match and match[1].lower() in PACKAGES:
                found.setdefault(match[1].lower(), {})[name] = match[2]
    result = {}
    for package in PACKAGES:
        versions = found.get(package, {})
        if len(versions) != len(REQUIREMENTS):
            raise WheelError(f"{package} is not pinned (==) in every one of "
                             f"{', '.join(REQUIREMENTS)}")
        if len(set(versions.values())) != 1:
            raise WheelError(f"{package} is pinned differently: " + ", ".join(
                f"{v} in {name}" for name, v in versions.items()))
        result[package] = next(iter(versions.values()))
    return result


def cache_dir() -> str:
    """The per-user folder the downloaded wheels are kept in."""
    return _usercache.user_cache_dir("wheels")


def _cached(folder: str, versions: dict[str, str]) -> list[str] | None:
    found = []
    for package, version in versions.items():
        matches = glob.glob(os.path.join(glob.escape(folder), f"{package}-{version}-*.whl"))
        if len(matches) != 1:
            return None
        found += matches
    return sorted(found)


def wheels_for(platform: str, python: str, versions: dict[str, str],
               cache: str | None = None) -> list[str]:
    """The wheels of `versions` for a Blender platform and a Python ("3.11"): from the cache, else
    downloaded by pip into it. NoWheels when the registry has none, RegistryUnreachable when pip
    cannot reach it, WheelError for any other failure of pip."""
    if platform not in PLATFORMS:
        raise WheelError(f"unknown platform {platform!r}: one of {', '.join(PLATFORMS)}")
    cache = cache or cache_dir()
    folder = os.path.join(cache, platform, f"py{python}")
    found = _cached(folder, versions)
    if found:
        return found
    os.makedirs(cache, exist_ok=True)
    # pip saves into a folder of its own first: an interrupted download leaves nothing in the cache.
    partial = tempfile.mkdtemp(prefix=".download-", dir=cache)
    try:
        command = [sys.executable, "-m", "pip", "download", "-vv", "--disable-pip-version-check",
                   "--only-binary=:all:", "--no-deps", "--platform", PLATFORMS[platform],
                   "--python-version", python, "--dest", partial,
                   *(f"{package}=={version}" for package, version in versions.items())]
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode:
            raise _pip_failure(result, platform, python, versions)
        os.makedirs(folder, exist_ok=True)
        for path in glob.glob(os.path.join(glob.escape(partial), "*.whl")):
            os.replace(path, os.path.join(folder, os.path.basename(path)))
    finally:
        shutil.rmtree(partial, ignore_errors=True)
    found = _cached(folder, versions)
    if not found:
        raise WheelError(f"pip download left no wheel of each of {', '.join(versions)} in {folder}")
    return found


def _pip_failure(result, platform: str, python: str, versions: dict[str, str]) -> WheelError:
    output = result.stdout + result.stderr
    errors = [line for line in output.splitlines() if line.startswith("ERROR:")]
    said = "; ".join(errors[-2:] or output.strip().splitlines()[-1:]) or "no output"
    if "No module named pip" in output:
        return WheelError(f"--with-numba downloads the wheels with pip, which {sys.executable} "
                          "does not have")
    if "Could not fetch URL" in output and "connection error" in output:
        return RegistryUnreachable(f"cannot reach the package registry to download the "
                                   f"{platform} wheels for Python {python}: {said}")
    if "No matching distribution found" in output:
        pinned = " and ".join(f"{p}=={v}" for p, v in versions.items())
        return NoWheels(f"the registry has no {pinned} wheel for {platform} "
                        f"({PLATFORMS[platform]}) and Python {python}")
    return WheelError(f"pip download failed for {platform}, Python {python}: {said}")

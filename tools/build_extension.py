"""Validate the extension's manifest and build the installable .zip, with Blender's own tool.

    python tools/build_extension.py [--output-dir DIR] [--validate-only]

Blender's `blender_ext.py` ships inside the bpy wheel (bpy/<version>/scripts/addons_core/bl_pkg/cli),
so this needs a Python with bpy installed (it is not imported, only found). What goes into the .zip
is decided by blender_manifest.toml's [build] paths_exclude_pattern.
"""

from __future__ import annotations

import argparse
import glob
import importlib.util
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def blender_ext() -> str:
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit("error: bpy is not installed in this Python; Blender's blender_ext.py "
                         "comes with it (pip install bpy)")
    for folder in spec.submodule_search_locations:
        found = sorted(glob.glob(os.path.join(folder, "*", "scripts", "addons_core", "bl_pkg",
                                              "cli", "blender_ext.py")))
        if found:
            return found[-1]
    raise SystemExit("error: blender_ext.py not found in the bpy package")


def run(*args) -> None:
    result = subprocess.run([sys.executable, blender_ext(), *args], cwd=ROOT)
    if result.returncode:
        raise SystemExit(result.returncode)


def validate() -> None:
    run("validate", ROOT)


def build(output_dir: str) -> str:
    """Validate, build, and return the path of the .zip."""
    validate()
    os.makedirs(output_dir, exist_ok=True)
    before = set(glob.glob(os.path.join(output_dir, "*.zip")))
    run("build", "--source-dir", ROOT, "--output-dir", output_dir)
    made = set(glob.glob(os.path.join(output_dir, "*.zip")))
    newest = max(made - before or made, key=os.path.getmtime)
    return newest


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output-dir", default=os.path.join(ROOT, "dist"),
                        help="where the .zip goes (default: dist/)")
    parser.add_argument("--validate-only", action="store_true", help="only validate")
    args = parser.parse_args(argv)
    if args.validate_only:
        validate()
    else:
        print(build(os.path.abspath(args.output_dir)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

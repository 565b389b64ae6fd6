"""Build the installable .zip of the extension, and validate it with Blender's own tool when one is
at hand.

    python3 tools/build_extension.py [--output-dir DIR] [--validate-only] [--blender PATH]

Needs nothing but Python 3.11 or newer (tomllib, zipfile). What goes into the .zip is decided by
blender_manifest.toml's [build] table, read the way Blender's `blender --command extension build`
reads it (`paths`, or gitignore-style `paths_exclude_pattern`), and the .zip is written to
<output-dir>/<id>-<version>.zip through a temporary file, so a failed build leaves no half-written
.zip.

Blender's validator (blender_ext.py) runs on the manifest and on the built .zip when one of these is
found, in this order: the bpy module in this Python (it ships the validator,
bpy/<version>/scripts/addons_core/bl_pkg/cli/blender_ext.py, found without importing bpy), the
Blender binary given with --blender or $BLENDER, or `blender` on PATH. Without any of them the .zip
is still built and a note on stderr says it was not validated; --validate-only then fails (exit 2).
Exit codes: 0 done, 1 Blender's validator refused the manifest or the .zip, 2 bad input or no
validator for --validate-only.
"""

from __future__ import annotations

import argparse
import fnmatch
import glob
import importlib.util
import os
import shutil
import subprocess
import sys
import tomllib
import zipfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MANIFEST = "blender_manifest.toml"
# Blender's own default when a manifest has no [build] table.
DEFAULT_EXCLUDE = ["__pycache__/", ".*", "/*.zip"]


class BuildError(Exception):
    """A problem with the manifest or the source tree, said in one line."""


def read_manifest(source_dir: str) -> dict:
    path = os.path.join(source_dir, MANIFEST)
    try:
        with open(path, "rb") as handle:
            manifest = tomllib.load(handle)
    except FileNotFoundError:
        raise BuildError(f"{path}: not found") from None
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise BuildError(f"{path}: {error}") from None
    for key in ("id", "version"):
        if not isinstance(manifest.get(key), str) or not manifest[key]:
            raise BuildError(f"{path}: `{key}` must be a non-empty string")
    return manifest


class ExcludePatterns:
    """[build] paths_exclude_pattern as Blender reads it: gitignore-style globs on paths relative
    to the source folder, a leading "/" anchors a pattern at the top, a trailing "/" matches
    folders only, "!" keeps what another pattern excludes (whatever the order). Blender's `**`
    is not supported here: such a manifest is refused rather than built differently."""

    def __init__(self, patterns: list[str]):
        self.exclude, self.keep = [], []
        for pattern in patterns:
            keep = pattern.startswith("!")
            pattern = pattern.lstrip("!") if keep else pattern.removeprefix("\\")
            if not pattern:
                continue
            if "**" in pattern:
                raise BuildError(f"paths_exclude_pattern {pattern!r}: `**` is not supported by "
                                 "this tool; build with `blender --command extension build`")
            anchored = pattern.startswith("/")
            folder_only = pattern.endswith("/")
            parts = [part for part in pattern.strip("/").split("/") if part]
            (self.keep if keep else self.exclude).append((parts, anchored, folder_only))

    @staticmethod
    def _matches(rule, parts: list[str], is_dir: bool) -> bool:
        pattern, anchored, folder_only = rule
        n = len(pattern)
        starts = [0] if anchored else range(len(parts) - n + 1)
        for start in starts:
            end = start + n
            if end > len(parts):
                continue
            if not all(fnmatch.fnmatchcase(p, q) for p, q in zip(parts[start:end], pattern)):
                continue
            if folder_only:
                # The match must name a folder: one the path runs on into, or the path itself.
                if end < len(parts) or is_dir:
                    return True
            elif end == len(parts):
                return True
        return False

    def excludes(self, relative_path: str, is_dir: bool) -> bool:
        parts = relative_path.split("/")
        if not any(self._matches(rule, parts, is_dir) for rule in self.exclude):
            return False
        return not any(self._matches(rule, parts, is_dir) for rule in self.keep)


def files_to_ship(source_dir: str, manifest: dict) -> list[str]:
    """The .zip's members, as paths relative to source_dir with "/" separators: the manifest and
    its wheels always, then [build] paths, or every file that paths_exclude_pattern keeps
    (symbolic links are skipped, as Blender skips them)."""
    build = manifest.get("build", {})
    always = [MANIFEST, *manifest.get("wheels", [])]
    if "paths" in build:
        listed = [path.lstrip("/") for path in build["paths"]]
        for path in listed:
            if not os.path.isfile(os.path.join(source_dir, path)):
                raise BuildError(f"{MANIFEST}: [build] paths: {path}: not a file")
        return list(dict.fromkeys(always + listed))
    patterns = ExcludePatterns(build.get("paths_exclude_pattern", DEFAULT_EXCLUDE))
    found = []
    for folder, dirs, files in os.walk(source_dir):
        relative = os.path.relpath(folder, source_dir).replace(os.sep, "/")
        prefix = "" if relative == "." else relative + "/"
        dirs[:] = sorted(d for d in dirs if not os.path.islink(os.path.join(folder, d))
                         and not patterns.excludes(prefix + d, is_dir=True))
        for name in sorted(files):
            path = prefix + name
            if os.path.islink(os.path.join(folder, name)) or path in always:
                continue
            if not patterns.excludes(path, is_dir=False):
                found.append(path)
    return always + found


def write_zip(source_dir: str, members: list[str], target: str, check=None) -> None:
    """Write the .zip beside its final name, pass it to `check` (which may raise), and only then
    rename it into place: a failed or refused build leaves no .zip behind."""
    temporary = os.path.join(os.path.dirname(target), "." + os.path.basename(target))
    try:
        with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as archive:
            for member in members:
                stored = zipfile.ZIP_STORED if member.endswith((".whl", ".zip")) else None
                archive.write(os.path.join(source_dir, member), member, compress_type=stored)
        if check is not None:
            check(temporary)
        os.replace(temporary, target)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def blender_ext_of_bpy() -> str | None:
    """Blender's blender_ext.py inside an installed bpy package, found without importing bpy."""
    try:
        spec = importlib.util.find_spec("bpy")
    except (ImportError, ValueError):
        return None
    for folder in (spec.submodule_search_locations or []) if spec else []:
        found = sorted(glob.glob(os.path.join(folder, "*", "scripts", "addons_core", "bl_pkg",
                                              "cli", "blender_ext.py")))
        if found:
            return found[-1]
    return None


def validator_command(blender: str | None) -> list[str] | None:
    """The command line that runs Blender's validator, or None when there is none to run."""
    script = blender_ext_of_bpy()
    if script:
        return [sys.executable, script]
    binary = blender or os.environ.get("BLENDER") or shutil.which("blender")
    if binary:
        return [binary, "--command", "extension"]
    return None


NO_VALIDATOR = ("Blender's validator not found: it needs a Python with bpy installed "
                "(pip install bpy), or a Blender 4.2+ binary (--blender PATH, $BLENDER or "
                "`blender` on PATH)")


def validate(command: list[str], path: str) -> None:
    result = subprocess.run([*command, "validate", path])
    if result.returncode:
        raise SystemExit(1)


def build(output_dir: str, source_dir: str = ROOT, blender: str | None = None) -> str:
    """Build the .zip into output_dir, validated by Blender's tool when one is found, and return
    its path. Raises BuildError for a bad manifest or tree or an unwritable output folder, and
    SystemExit(1) when Blender's validator refuses the manifest or the .zip."""
    manifest = read_manifest(source_dir)
    members = files_to_ship(source_dir, manifest)
    command = validator_command(blender)
    if command:
        validate(command, source_dir)
    target = os.path.join(output_dir, f"{manifest['id']}-{manifest['version']}.zip")
    try:
        os.makedirs(output_dir, exist_ok=True)
        write_zip(source_dir, members, target,
                  check=(lambda path: validate(command, path)) if command else None)
    except OSError as error:
        raise BuildError(f"{error.filename or output_dir}: cannot write the .zip: "
                         f"{error.strerror or error}") from None
    if not command:
        print(f"note: {target} was built but not validated. {NO_VALIDATOR}.", file=sys.stderr)
    return target


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output-dir", default=os.path.join(ROOT, "dist"),
                        help="where the .zip goes (default: dist/ of the repository)")
    parser.add_argument("--validate-only", action="store_true",
                        help="only run Blender's validator on the manifest; fails without one")
    parser.add_argument("--blender", metavar="PATH",
                        help="the Blender binary whose validator to use when this Python has no "
                             "bpy (default: $BLENDER, else `blender` on PATH)")
    args = parser.parse_args(argv)
    try:
        if args.validate_only:
            read_manifest(ROOT)
            command = validator_command(args.blender)
            if command is None:
                print(f"error: {NO_VALIDATOR}.", file=sys.stderr)
                return 2
            validate(command, ROOT)
        else:
            print(build(os.path.abspath(args.output_dir), blender=args.blender))
    except BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Build the installable .zip of the extension, and validate it with Blender's own tool when one is
at hand.

    python3 tools/build_extension.py [--output-dir DIR] [--validate-only] [--blender PATH]
                                     [--with-numba [--platforms linux-x64,...]]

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
--with-numba builds, instead of the one numpy-only .zip, one .zip per platform,
<id>-<version>-<platform>.zip as Blender's `build --split-platforms` names it, that bundles the
numba and llvmlite wheels for Python 3.11 and 3.13 unmodified (bundled_wheels.py downloads them
with pip and keeps them in a per-user cache). The source manifest stays numpy-only: the built one
gets `platforms` and `wheels`, and the `[build.generated]` table Blender's split build adds, so each
.zip is byte for byte what Blender builds from a manifest that lists its wheels. By default every
platform is built whose wheels the registry has for both Pythons (the others are named on stderr).

Exit codes: 0 done, 1 Blender's validator refused the manifest or the .zip, 2 bad input, no
validator for --validate-only, or wheels that cannot be had.
"""

from __future__ import annotations

import argparse
import fnmatch
import glob
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile

import bundled_wheels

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


def write_zip(entries: list[tuple[str, str | bytes]], target: str, check=None) -> None:
    """Write the .zip of (name in the .zip, file path or content) entries beside its final name,
    pass it to `check` (which may raise), and only then rename it into place: a failed or refused
    build leaves no .zip behind."""
    temporary = os.path.join(os.path.dirname(target), "." + os.path.basename(target))
    try:
        with zipfile.ZipFile(temporary, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as archive:
            for member, source in entries:
                stored = zipfile.ZIP_STORED if member.endswith((".whl", ".zip")) else None
                if isinstance(source, bytes):
                    archive.writestr(member, source, compress_type=stored)
                else:
                    archive.write(source, member, compress_type=stored)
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
    return _build(output_dir, source_dir, blender, {None: []})[0]


def build_with_wheels(output_dir: str, wheels: dict[str, list[str]], source_dir: str = ROOT,
                      blender: str | None = None) -> list[str]:
    """One .zip per platform of `wheels` ({"linux-x64": [wheel paths]}), each bundling that
    platform's wheels, validated like build's; returns their paths."""
    manifest = read_manifest(source_dir)
    for key in ("wheels", "platforms"):
        if key in manifest:
            raise BuildError(f"{MANIFEST} sets `{key}` itself: the source manifest stays "
                             "numpy-only, the wheels go into the built manifests only")
    return _build(output_dir, source_dir, blender, wheels)


def _build(output_dir, source_dir, blender, wheels_by_platform) -> list[str]:
    manifest = read_manifest(source_dir)
    members = files_to_ship(source_dir, manifest)
    command = validator_command(blender)
    if command:
        validate(command, source_dir)
    with open(os.path.join(source_dir, MANIFEST), encoding="utf-8") as handle:
        manifest_text = handle.read()
    built = []
    try:
        os.makedirs(output_dir, exist_ok=True)
        for platform, wheels in wheels_by_platform.items():
            name = f"{manifest['id']}-{manifest['version']}"
            entries = [(member, os.path.join(source_dir, member)) for member in members]
            if platform is not None:
                name += "-" + platform.replace("-", "_")
                entries = _with_wheels(entries, manifest_text, platform, wheels)
            target = os.path.join(output_dir, name + ".zip")
            write_zip(entries, target,
                      check=(lambda path: validate(command, path)) if command else None)
            built.append(target)
    except OSError as error:
        raise BuildError(f"{error.filename or output_dir}: cannot write the .zip: "
                         f"{error.strerror or error}") from None
    if not command:
        for target in built:
            print(f"note: {target} was built but not validated. {NO_VALIDATOR}.",
                  file=sys.stderr)
    return built


def _with_wheels(entries, manifest_text: str, platform: str, wheels: list[str]):
    """A platform's .zip entries: its own manifest, its wheels in wheels/ (where Blender's
    builder puts the wheels a manifest lists), then the rest."""
    wheels = sorted(wheels, key=os.path.basename)
    names = [f"wheels/{os.path.basename(path)}" for path in wheels]
    text = manifest_for_platform(manifest_text, platform, [f"./{name}" for name in names])
    return [(MANIFEST, text.encode("utf-8")), *zip(names, wheels),
            *(entry for entry in entries if entry[0] != MANIFEST)]


def toml_string(text: str) -> str:
    """A TOML string as Blender's builder writes one (toml_repr_string in blender_ext.py)."""
    literal = set("0123456789abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ/_-. ")
    return '"' + "".join(c if c in literal else (f"\\u{ord(c):04x}" if ord(c) <= 0xffff else
                                                 f"\\U{ord(c):08x}") for c in text) + '"'


def manifest_for_platform(text: str, platform: str, wheels: list[str]) -> str:
    """The source manifest with top-level `platforms` and `wheels` (what Blender reads when it
    installs the .zip and at every start), followed by the `[build.generated]` table that
    Blender's `build --split-platforms` appends (what its validator and servers read)."""
    keys = (f"platforms = [{toml_string(platform)}]\nwheels = [\n"
            + "".join(f"  {toml_string(wheel)},\n" for wheel in wheels) + "]\n\n")
    first_table = re.search(r"^[ \t]*\[", text, re.MULTILINE)
    at = first_table.start() if first_table else len(text)
    listed = ", ".join(toml_string(wheel) for wheel in wheels)
    result = (text[:at] + keys + text[at:] + "\n\n# BEGIN GENERATED CONTENT.\n"
              "# This must not be included in source manifests.\n[build.generated]\n"
              f"platforms = [{toml_string(platform)}]\nwheels = [{listed}]\n"
              "# END GENERATED CONTENT.\n")
    expected = tomllib.loads(text)
    expected.update(platforms=[platform], wheels=wheels)
    expected.setdefault("build", {})["generated"] = {"platforms": [platform], "wheels": wheels}
    if tomllib.loads(result) != expected:
        raise BuildError(f"{MANIFEST}: cannot add `platforms` and `wheels` before its first table")
    return result


def numba_wheels(platforms: list[str] | None) -> dict[str, list[str]]:
    """The numba and llvmlite wheels of each platform, for every Python in bundled_wheels.PYTHONS.
    Without a list of platforms, every platform whose wheels the registry has; those it has not
    are named on stderr. Raises BuildError when none can be had, or a named one cannot."""
    versions = bundled_wheels.pins()
    found = {}
    for platform in platforms or bundled_wheels.PLATFORMS:
        try:
            found[platform] = [wheel for python in bundled_wheels.PYTHONS
                               for wheel in bundled_wheels.wheels_for(platform, python, versions)]
        except bundled_wheels.NoWheels as error:
            if platforms:
                raise BuildError(str(error)) from None
            print(f"note: no {platform} .zip: {error}", file=sys.stderr)
        except bundled_wheels.WheelError as error:
            raise BuildError(str(error)) from None
    if not found:
        raise BuildError("no platform has numba wheels for every Python")
    return found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output-dir", default=os.path.join(ROOT, "dist"),
                        help="where the .zip goes (default: dist/ of the repository)")
    parser.add_argument("--validate-only", action="store_true",
                        help="only run Blender's validator on the manifest; fails without one")
    parser.add_argument("--blender", metavar="PATH",
                        help="the Blender binary whose validator to use when this Python has no "
                             "bpy (default: $BLENDER, else `blender` on PATH)")
    parser.add_argument("--with-numba", action="store_true",
                        help="build one .zip per platform bundling the numba and llvmlite wheels "
                             "for Python 3.11 and 3.13 (downloaded with pip, kept in "
                             f"{bundled_wheels.cache_dir()})")
    parser.add_argument("--platforms", type=lambda text: [p for p in text.split(",") if p],
                        help="with --with-numba: the platforms to build, comma-separated, of "
                             f"{', '.join(bundled_wheels.PLATFORMS)} (default: every one the "
                             "registry has wheels for)")
    args = parser.parse_args(argv)
    if args.platforms and not args.with_numba:
        parser.error("--platforms goes with --with-numba")
    for platform in args.platforms or ():
        if platform not in bundled_wheels.PLATFORMS:
            parser.error(f"--platforms: unknown platform {platform!r}; one of "
                         f"{', '.join(bundled_wheels.PLATFORMS)}")
    try:
        if args.validate_only:
            read_manifest(ROOT)
            command = validator_command(args.blender)
            if command is None:
                print(f"error: {NO_VALIDATOR}.", file=sys.stderr)
                return 2
            validate(command, ROOT)
        elif args.with_numba:
            wheels = numba_wheels(args.platforms)
            for path in build_with_wheels(os.path.abspath(args.output_dir), wheels,
                                          blender=args.blender):
                print(path)
        else:
            print(build(os.path.abspath(args.output_dir), blender=args.blender))
    except BuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Where a run lives and with what it runs: its folder (from the preferences, never from a
.blend), the interpreter and cluster of the preferences, the engine's command line, and the folders
the child process needs (compiled-code cache, the extensions' wheels).
"""

from __future__ import annotations

import datetime
import errno
import os
import re
import secrets
import sys

import bpy

from ..creeper_addon import dask_eval
from ..properties.preferences import ADDON_PACKAGE
from ..properties.presets import settings_flags

ENGINE_PARENT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODEL_FILE = "model.txt"


def runs_root() -> str:
    """Where run folders go: the Runs Folder of the add-on's preferences, else the extension's
    user folder, or (when loaded as a plain add-on or module, which has no such folder)
    Blender's user data folder. OSError if the chosen folder cannot be had."""
    addon = bpy.context.preferences.addons.get(ADDON_PACKAGE)
    chosen = addon.preferences.runs_folder if addon and addon.preferences else ""
    if chosen:
        if chosen.startswith("//"):
            raise OSError(errno.EINVAL, "a Runs Folder serves every .blend, so it cannot be "
                                        "relative to one", chosen)
        path = os.path.abspath(os.path.expanduser(chosen))
        os.makedirs(path, exist_ok=True)
        return path
    try:
        return bpy.utils.extension_path_user(ADDON_PACKAGE, path="runs", create=True)
    except ValueError:
        return bpy.utils.user_resource('DATAFILES', path=os.path.join("creeper", "runs"),
                                       create=True)


class Evaluation:
    """Where runs are evaluated, from the add-on's preferences (never from a .blend): the
    interpreter that runs the engine (None: Blender's) and the engine's options for a cluster."""

    def __init__(self):
        addon = bpy.context.preferences.addons.get(ADDON_PACKAGE)
        prefs = addon.preferences if addon else None
        self.python = self._python(prefs.evolution_python if prefs else "")
        address = prefs.dask_scheduler.strip() if prefs else ""
        self.flags, self.remote = [], False
        self.destination = "this machine"
        if not address:
            return
        tls = {f"tls_{k}": getattr(prefs, f"dask_tls_{k}") or None for k in ("ca", "cert", "key")}
        try:
            where = dask_eval.parse_address(address, **tls)
        except dask_eval.DaskSetupError as e:
            raise ValueError(f"the Dask Scheduler preference: {e}") from None
        self.remote = where.local is None
        if self.remote and not bpy.app.online_access:
            raise ValueError(f"online access is off (Preferences > System), so the Dask "
                             f"scheduler {address} is not used: allow it, or clear the Dask "
                             "Scheduler preference")
        self.flags = ["--dask", address]
        for key, path in tls.items():
            if path:
                self.flags += [f"--dask-{key.replace('_', '-')}", path]
        self.destination = where.describe()

    @staticmethod
    def _python(path: str) -> str | None:
        if not path:
            return None
        if path.startswith("//"):
            raise ValueError(f"the Evolution Python preference {path} serves every .blend, so it "
                             "cannot be relative to one")
        path = os.path.abspath(os.path.expanduser(path))
        if not (os.path.isfile(path) and os.access(path, os.X_OK)):
            raise ValueError(f"the Evolution Python preference {path} is not a program this "
                             "machine can run")
        return path


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_")[:40] or "creature"


def new_run_dir(obj) -> str:
    """A new, empty run folder named after the object and the time (OSError if impossible)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = os.path.join(runs_root(), f"{_slug(obj.name)}-{stamp}-{secrets.token_hex(3)}")
    os.makedirs(path)
    return path


def numba_cache_dir() -> str:
    """Where the engine's numba backend keeps its compiled code: NUMBA_CACHE_DIR if set, else
    the extension's user folder (Blender's user data folder for a plain add-on)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    try:
        return bpy.utils.extension_path_user(ADDON_PACKAGE, path="numba", create=True)
    except ValueError:
        return bpy.utils.user_resource('DATAFILES', path=os.path.join("creeper", "numba"),
                                       create=True)


def wheels_site_packages() -> str | None:
    """The folder Blender installs the extensions' wheels into (the numba build's numba and
    llvmlite), for Blender's Python; None while it has none. bpy.utils has no function for it:
    this is the path addon_utils builds, <extensions>/.local/lib/pythonX.Y/site-packages."""
    path = os.path.join(bpy.utils.user_resource('EXTENSIONS'), ".local", "lib",
                        "python{}.{}".format(*sys.version_info[:2]), "site-packages")
    return path if os.path.isdir(path) else None


def evolve_args(model_path: str, run_dir: str, settings, resume: bool = False,
                evaluation: Evaluation | None = None) -> list[str]:
    """The engine command line for a run of `settings` (an Object.creeper)."""
    return ["evolve", model_path, "--out", run_dir, "--json", "--watch-stdin",
            *settings_flags(settings, resume), *(["--resume"] if resume else []),
            *(evaluation.flags if evaluation else [])]

"""The per-user cache folder that Creeper's downloads and compiled code go into, never into the
repository or the extension's own folder. Stdlib only: tools/ load this file on its own, without
the engine (and so without numpy)."""

from __future__ import annotations

import os
import sys


def user_cache_dir(name: str) -> str:
    """<user cache>/creeper/<name>: ~/.cache (or $XDG_CACHE_HOME) on Linux, ~/Library/Caches on
    macOS, %LOCALAPPDATA% on Windows."""
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or os.path.expanduser(r"~\AppData\Local")
    elif sys.platform == "darwin":
        base = os.path.expanduser("~/Library/Caches")
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache")
    return os.path.join(base, "creeper", name)

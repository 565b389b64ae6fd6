"""Atomic file writes: a reader never sees a half-written file, a crash never leaves one."""

from __future__ import annotations

import json
import os
import tempfile


def write_bytes_atomic(path, data: bytes) -> None:
    """Write `data` to a temporary file beside `path`, flush it to disk, then rename it over."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix="-" + os.path.basename(path), dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_text_atomic(path, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path, obj) -> None:
    write_text_atomic(path, json.dumps(obj, separators=(",", ":")) + "\n")


class JsonFileError(ValueError):
    """A JSON file that is missing, truncated, malformed or of another kind; str() says which."""


def read_json(path, kind: str) -> dict:
    """Read a JSON object written by this engine; `kind` names it in messages ("genome", …)."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except (OSError, UnicodeDecodeError) as e:
        raise JsonFileError(f"{path}: cannot read {kind}: {getattr(e, 'strerror', None) or e}")
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise JsonFileError(f"{path}:{e.lineno}: not a valid {kind} file ({e.msg}; "
                            "truncated or not JSON?)") from None
    if not isinstance(obj, dict):
        raise JsonFileError(f"{path}: not a {kind} file (expected a JSON object)")
    return obj

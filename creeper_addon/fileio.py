"""Atomic file writes: a reader never sees a half-written file, a crash never leaves one."""

from __future__ import annotations

import errno
import json
import os
import re
import secrets
import stat


def atomic_target(path) -> str:
    """The file write_bytes_atomic(path) replaces: where symbolic links point. OSError if that
    is not a regular file (a device, a folder), which it never writes over."""
    path = os.path.realpath(os.fspath(path))
    if os.path.exists(path) and not os.path.isfile(path):
        raise OSError(errno.EINVAL, "not a regular file", path)
    return path


def _temporary_name(name: str) -> str:
    """The name of the temporary file write_bytes_atomic writes beside `name`."""
    return f".tmp-{secrets.token_hex(6)}-{name}"


_TEMPORARY = re.compile(r"\.tmp-[0-9a-f]{12}-(.*)")
"""What _temporary_name gives, with the name it is for."""


def remove_temporaries(folder, names) -> None:
    """Remove the temporaries of `names` that a writer killed mid-write (kill -9) left behind."""
    for entry in os.listdir(folder):
        found = _TEMPORARY.fullmatch(entry)
        if found and found.group(1) in names:
            try:
                os.unlink(os.path.join(folder, entry))
            except FileNotFoundError:
                pass


def write_bytes_atomic(path, data: bytes) -> None:
    """Write `data` to a temporary file beside `path`, flush it to disk, then rename it over.

    Through a symbolic link to where it points; with the mode of the file it replaces, or for a
    new file the umask's (as open() would give it); never over what is not a regular file."""
    path = atomic_target(path)
    folder, name = os.path.split(path)
    tmp = os.path.join(folder, _temporary_name(name))
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0),
                     0o666)
    except OSError as e:
        raise OSError(e.errno, e.strerror, path) from None    # the file meant, not the temp one
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        if os.path.exists(path):
            os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_text_atomic(path, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def json_text(obj) -> str:
    """A JSON file's text as this engine writes it."""
    return json.dumps(obj, separators=(",", ":")) + "\n"


def write_json_atomic(path, obj) -> None:
    write_text_atomic(path, json_text(obj))


class JsonFileError(ValueError):
    """A JSON file that is missing, truncated, malformed or of another kind; str() says which."""


def read_json(path, kind: str) -> dict:
    """Read a JSON object written by this engine; `kind` names it in messages ("genome", …)."""
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8-sig") as f:
            text = f.read()
    except (OSError, UnicodeDecodeError) as e:
        raise JsonFileError(f"{path}: cannot read {kind}: {getattr(e, 'strerror', None) or e}")
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise JsonFileError(f"{path}:{e.lineno}: not a valid {kind} file ({e.msg}; "
                            "truncated or not JSON?)") from None
    except RecursionError:
        raise JsonFileError(f"{path}: not a {kind} file (nested too deeply)") from None
    except ValueError:      # not a decoding error: an integer of over 4300 digits
        raise JsonFileError(f"{path}: not a valid {kind} file (a number too long to read)") \
            from None
    if not isinstance(obj, dict):
        raise JsonFileError(f"{path}: not a {kind} file (expected a JSON object)")
    return obj

"""One writer per run folder: a lock file that says who writes the folder, held while it does.

The lock is an operating-system lock on DIR/run.lock (flock; a byte-range lock on Windows),
which the system releases when its process ends however it ends (kill -9 included), so taking it
cannot race and a dead holder never blocks. The file also says who holds it: host, pid and since
when, for the message that refuses a second writer, and so that a lock left by a process of
another host, whose liveness this host cannot see (shared storage without network locks), is
refused rather than taken over. The file stays, emptied, when its holder lets go.
"""

from __future__ import annotations

import datetime
import errno
import json
import os
import socket

try:
    import fcntl
except ImportError:         # Windows
    fcntl = None
    import msvcrt

LOCK_FILE = "run.lock"
_WINDOWS_LOCK_OFFSET = 1 << 30
"""Windows locks a byte range, and a locked byte cannot be read: lock one far past the text."""

_held: set[int] = set()
"""File descriptors of the locks this process holds, closed in forked children (below)."""


class RunLocked(OSError):
    """The folder is being written by another process; str() is the whole one-line message."""


def _close_in_child() -> None:
    # A forked evaluation worker shares the parent's open lock: were it to keep its copy, the
    # lock would outlive a parent killed with -9 until the worker noticed. Only the parent holds.
    for fd in _held:
        try:
            os.close(fd)
        except OSError:
            pass
    _held.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_in_child)


def _try_lock(fd: int) -> bool:
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        else:
            os.lseek(fd, _WINDOWS_LOCK_OFFSET, os.SEEK_SET)
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
    except OSError as e:
        if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES, errno.EDEADLK):
            return False
        raise
    return True


def _read_holder(fd: int) -> dict | None:
    """The holder the file names, None if it names nobody (empty, or being written)."""
    os.lseek(fd, 0, os.SEEK_SET)
    text = os.read(fd, 4096)
    try:
        holder = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None
    return holder if isinstance(holder, dict) else None


def describe(holder: dict | None) -> str:
    """'pid 123 on host farm-7 since 2026-12-19 20:14:03 UTC', or what is known of it."""
    if not holder:
        return "another process"
    return (f"pid {holder.get('pid', '?')} on host {holder.get('host', '?')} since "
            f"{holder.get('since', '?')}")


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")


class RunLock:
    """The lock of one run folder, held from take() until release() (or the process's end)."""

    def __init__(self, folder: str, fd: int, took_over: dict | None):
        self.folder, self.fd = folder, fd
        self.took_over = took_over
        """The holder named in the file that this lock replaced: a process on this host that
        ended without letting go (killed, say). None if the file named nobody."""

    @property
    def path(self) -> str:
        return os.path.join(self.folder, LOCK_FILE)

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            os.ftruncate(self.fd, 0)    # names nobody: a later reader sees a free folder
        finally:
            _held.discard(self.fd)
            os.close(self.fd)           # lets go of the lock
            self.fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()


def _refusal(folder: str, fd: int) -> tuple[str | None, dict | None]:
    """(why this process may not write `folder`, or None; the holder the file names)."""
    path = os.path.join(folder, LOCK_FILE)
    if not _try_lock(fd):
        return (f"{folder} is being written by {describe(_read_holder(fd))}; wait for that "
                f"run to end or stop it (lock file {path})"), None
    named = _read_holder(fd)
    if named is not None and named.get("host") != socket.gethostname():
        # Locked there, its lock may not reach here (shared storage): only its host knows.
        return (f"{folder} is being written by {describe(named)}, as far as this host can "
                f"tell; if that process has ended, delete {path}"), named
    return None, named


def take(folder: str) -> RunLock:
    """Lock the run folder `folder` (which must exist) for this process, or raise RunLocked
    naming the holder. A lock whose holder ended without letting go is taken over: the returned
    lock's took_over names it, for the caller to say so."""
    fd = os.open(os.path.join(folder, LOCK_FILE), os.O_RDWR | os.O_CREAT
                 | getattr(os, "O_BINARY", 0), 0o666)
    try:
        refused, previous = _refusal(folder, fd)
        if refused:
            raise RunLocked(refused)
        me = {"host": socket.gethostname(), "pid": os.getpid(), "since": _now()}
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, (json.dumps(me) + "\n").encode("utf-8"))
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        raise
    _held.add(fd)
    return RunLock(folder, fd, previous)


def refusal(folder: str) -> str | None:
    """The message take(folder) would refuse with now, None if it would not: for a program
    (Blender's Resume) that checks before it starts a writer. Changes nothing."""
    try:
        fd = os.open(os.path.join(folder, LOCK_FILE), os.O_RDWR | getattr(os, "O_BINARY", 0))
    except FileNotFoundError:
        return None
    try:
        return _refusal(folder, fd)[0]
    finally:
        os.close(fd)    # lets go of the lock _refusal may have taken to look

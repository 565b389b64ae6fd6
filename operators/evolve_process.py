"""The engine's `evolve --json` as a child process, and the one reader of its output.

No bpy here: this is plain process handling, shared by the modal operator (which polls without
ever blocking) and by background mode (which waits on the same queue until the process ends).
"""

from __future__ import annotations

import collections
import json
import os
import queue
import subprocess
import sys
import threading
import time

TERMINATE_AFTER_SECONDS = 5.0
STOP_GRACE_SECONDS = 20.0
"""How long a stopped run may take to write its checkpoint before it is terminated, then killed."""

EOF_GRACE_SECONDS = 2.0
"""How long after the child's exit its output may still be arriving."""

_EXIT = object()
"""Put on the queue by the stdout reader when the process closes its output."""


class EvolveProcess:
    """`python -m creeper_addon evolve …` with stdin and stdout piped.

    stdin is never written: the child watches it (`--watch-stdin`) and stops when it closes, so
    the child cannot outlive Blender even if Blender crashes. Threads move stdout lines into a
    queue and keep the tail of stderr, so reading never blocks the caller.
    """

    def __init__(self, args, engine_parent: str, python: str | None = None,
                 env_more: dict | None = None, site_packages: str | None = None):
        """`site_packages`: a folder of packages the child imports before its own (with
        Blender's Python, the extensions' wheels: the bundled numba)."""
        env = {**os.environ, **(env_more or {})}
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (engine_parent, site_packages, env.get("PYTHONPATH", "")) if p)
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONDONTWRITEBYTECODE"] = "1"  # nothing may be written inside the extension
        # The extension's own engine, run by Blender's Python or the one the user chose.
        self.args = [python or sys.executable, "-m", "creeper_addon", *args]
        self.process = subprocess.Popen(
            self.args, cwd=engine_parent, env=env, stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, encoding="utf-8",
            errors="replace", bufsize=1)
        self.lines: queue.Queue = queue.Queue()
        self.stderr_tail: collections.deque = collections.deque(maxlen=40)
        self.stop_requested_at = None
        self._closed = False
        self._exited_at = None
        self._terminated = False
        self._threads = [threading.Thread(target=self._read_stdout, daemon=True),
                         threading.Thread(target=self._read_stderr, daemon=True)]
        for thread in self._threads:
            thread.start()

    def _read_stdout(self):
        for line in self.process.stdout:
            self.lines.put(line)
        self.lines.put(_EXIT)

    def _read_stderr(self):
        for line in self.process.stderr:
            self.stderr_tail.append(line.rstrip("\n"))

    def events(self, timeout: float = 0.0):
        """The events that arrived (each a dict; a non-JSON line becomes {"event": "log"}).

        timeout 0 returns at once (the modal operator); a positive timeout waits up to that long
        for the first event (background mode). After the end, "exit" closes the list with the
        process's return code and the tail of its stderr.
        """
        out = []
        block = timeout != 0.0
        while not self._closed:
            try:
                line = self.lines.get(block=block, timeout=timeout if block else None)
            except queue.Empty:
                if not self._exited_without_eof():
                    break
                line = _EXIT
            if line is _EXIT:
                self._closed = True
                self._close_pipes()
                out.append({"event": "exit", "returncode": self.process.wait(),
                            "stderr": "\n".join(self.stderr_tail)})
                break
            out.append(_parse(line))
            block = False
        return out

    def _close_pipes(self) -> None:
        """After the exit: close the pipes whose readers are done (a reader still blocked, on a
        pipe a left-behind worker holds, keeps its pipe)."""
        pipes = (self.process.stdout, self.process.stderr)
        for thread, pipe in zip(self._threads, pipes):
            thread.join(timeout=2.0)
            if not thread.is_alive():
                pipe.close()
        try:
            self.process.stdin.close()
        except OSError:
            pass

    def _exited_without_eof(self) -> bool:
        # A worker the child left behind may hold stdout open after the child itself is gone.
        if self.process.poll() is None:
            return False
        if self._exited_at is None:
            self._exited_at = time.monotonic()
        return time.monotonic() - self._exited_at > EOF_GRACE_SECONDS

    @property
    def finished(self) -> bool:
        return self._closed

    def stop(self) -> None:
        """Ask the child to stop cleanly: closing its stdin makes it write its checkpoint and
        exit as stopped (cli.EXIT_STOPPED; on every OS, unlike signals)."""
        if self.stop_requested_at is None:
            self.stop_requested_at = time.monotonic()
        try:
            self.process.stdin.close()
        except OSError:
            pass

    def kill_if_overdue(self) -> None:
        """After a stop: SIGTERM if the child is slow to go, SIGKILL if it is stuck."""
        if self.stop_requested_at is None or self.process.poll() is not None:
            return
        waited = time.monotonic() - self.stop_requested_at
        if waited > STOP_GRACE_SECONDS:
            self.process.kill()
        elif waited > TERMINATE_AFTER_SECONDS and not self._terminated:
            self._terminated = True
            self.process.terminate()

    def stop_and_wait(self) -> None:
        """Stop and wait for the exit (quitting Blender, loading a file, disabling)."""
        self.stop()
        while self.process.poll() is None:
            self.kill_if_overdue()
            time.sleep(0.05)
        self._close_pipes()


def _parse(line: str) -> dict:
    text = line.strip()
    try:
        event = json.loads(text)
    except json.JSONDecodeError:
        return {"event": "log", "text": text}
    return event if isinstance(event, dict) and "event" in event else {"event": "log",
                                                                       "text": text}

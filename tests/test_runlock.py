"""One writer per run folder: a second evolve on a folder being written is refused with a line
naming the writer; the lock of a writer killed with -9 is taken over with a message."""

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap

import pytest

from creeper_addon import runlock

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EVOLVE = [sys.executable, "-m", "creeper_addon", "evolve"]
LONG_RUN = ["--population", "6", "--generations", "100000", "--seconds", "1.0", "--hidden",
            "3", "--json"]


def start_writer(worm_file, out, *extra):
    """An evolve that has written its first generation into `out`."""
    proc = subprocess.Popen([*EVOLVE, worm_file, "--out", str(out), *LONG_RUN, *extra],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if json.loads(line)["event"] == "generation":
            return proc
    raise AssertionError(f"the writer ended: {proc.wait()} {proc.stderr.read()}")


def cli(*args):
    return subprocess.run([*EVOLVE, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


def test_a_second_evolve_on_a_folder_being_written_is_refused_naming_the_writer(
        worm_file, tmp_path):
    out = tmp_path / "run"
    first = start_writer(worm_file, out)
    try:
        before = (out / "checkpoint.json").stat().st_mtime_ns
        for second in (cli(worm_file, "--out", out, "--resume"),
                       cli(worm_file, "--out", out, "--overwrite", "--generations", "3")):
            assert second.returncode == 2
            assert second.stderr.count("\n") == 1, second.stderr
            assert f"pid {first.pid} on host {socket.gethostname()} since " in second.stderr
            assert "is being written by" in second.stderr
        assert first.poll() is None, "the first writer goes on"
        first.send_signal(signal.SIGTERM)
        assert first.wait(timeout=60) == 130
        assert (out / "checkpoint.json").stat().st_mtime_ns > before
    finally:
        first.kill()
        first.wait()
    # Once the writer has ended the folder is free again, with no message about a takeover.
    done = json.loads((out / "checkpoint.json").read_text())["generation"]
    after = cli(worm_file, "--out", out, "--resume", "--generations", str(done + 1),
                "--workers", "1")
    assert after.returncode == 0, after.stderr
    assert "taking over" not in after.stderr
    assert runlock.refusal(str(out)) is None


def test_the_lock_of_a_writer_killed_with_9_is_taken_over_with_a_message(worm_file, tmp_path):
    out = tmp_path / "run"
    # Two workers: forked while the lock is held, they must not keep it after their parent died.
    first = start_writer(worm_file, out, "--workers", "2")
    first.kill()
    first.wait()
    held = json.loads((out / "run.lock").read_text())
    assert held["pid"] == first.pid
    resumed = cli(worm_file, "--out", out, "--resume", "--generations", "4", "--workers", "1")
    assert resumed.returncode == 0, resumed.stderr
    assert (f"taking over from pid {first.pid} on host {socket.gethostname()} since "
            f"{held['since']}") in resumed.stderr
    assert json.loads((out / "checkpoint.json").read_text())["generation"] == 4
    assert (out / "run.lock").read_text() == "", "a lock let go of names nobody"


def test_a_forked_child_does_not_keep_its_parents_lock(tmp_path):
    # The parent takes the lock, forks a child that lives on, and dies with -9.
    script = textwrap.dedent(f"""
        import os, signal, time
        from creeper_addon import runlock
        lock = runlock.take({str(tmp_path)!r})
        started, child_started = os.pipe()
        if os.fork() == 0:
            os.write(child_started, b"!")   # past fork's hooks
            time.sleep(60)
            os._exit(0)
        os.read(started, 1)
        print("locked", flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=ROOT, stdout=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        assert proc.stdout.readline() == "locked\n"
        proc.wait()
        assert runlock.refusal(str(tmp_path)) is None
        lock = runlock.take(str(tmp_path))
        assert lock.took_over["pid"] == proc.pid
        lock.release()
    finally:
        os.killpg(proc.pid, signal.SIGKILL)    # the child


def test_one_process_cannot_take_a_folder_twice_and_can_after_letting_go(tmp_path):
    with runlock.take(str(tmp_path)) as lock:
        assert lock.took_over is None
        with pytest.raises(runlock.RunLocked, match=f"pid {os.getpid()} on host "):
            runlock.take(str(tmp_path))
        assert f"pid {os.getpid()}" in runlock.refusal(str(tmp_path))
    assert runlock.refusal(str(tmp_path)) is None
    runlock.take(str(tmp_path)).release()


def test_a_lock_left_by_another_host_is_refused_not_taken_over(tmp_path):
    # Its host may still run it: shared storage does not always carry locks between hosts.
    left = {"host": "render-node-7", "pid": 4242, "since": "2026-12-19 03:00:00 UTC"}
    (tmp_path / "run.lock").write_text(json.dumps(left))
    message = runlock.refusal(str(tmp_path))
    assert "pid 4242 on host render-node-7 since 2026-12-19 03:00:00 UTC" in message
    assert f"delete {tmp_path / 'run.lock'}" in message
    with pytest.raises(runlock.RunLocked):
        runlock.take(str(tmp_path))
    assert json.loads((tmp_path / "run.lock").read_text()) == left, "refusing changes nothing"

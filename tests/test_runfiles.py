"""A run folder's history is appended a line per generation beside a small checkpoint that says
how much of it is the run's: what a kill leaves past that (a torn line, a generation whose
checkpoint never came) is ignored on resume, and the resumed run equals an uninterrupted one."""

import json
import os
import subprocess
import sys

from creeper_addon import runfiles

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN = ["--population", "5", "--seconds", "0.5", "--hidden", "3", "--seed", "3",
       "--workers", "1"]


def evolve(*args):
    return subprocess.run([sys.executable, "-m", "creeper_addon", "evolve", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


def files(folder):
    return {name: (folder / name).read_bytes() for name in runfiles.OUTPUTS}


def test_each_generation_appends_a_line_and_the_checkpoint_names_their_length(worm_file,
                                                                              tmp_path):
    out = tmp_path / "run"
    assert evolve(worm_file, "--out", out, "--generations", 3, *RUN).returncode == 0
    header, *rows = [json.loads(line) for line in (out / "history.jsonl").read_text()
                     .splitlines()]
    assert header == {"format": "creeper-history-lines", "version": 1, "model": "worm",
                      "population": 5}
    assert [row["generation"] for row in rows] == [1, 2, 3]
    checkpoint = json.loads((out / "checkpoint.json").read_text())
    assert checkpoint["version"] == 7
    assert checkpoint["history"] == {"file": "history.jsonl", "generations": 3,
                                     "bytes": (out / "history.jsonl").stat().st_size}
    summary = json.loads((out / "history.json").read_text())
    assert summary["fitness"] == [row["fitness"] for row in rows]
    assert summary["best"] == [row["best"] for row in rows] == [max(r["fitness"]) for r in rows]


def test_what_a_kill_leaves_past_the_checkpoint_is_ignored_and_the_run_equals_a_whole_one(
        worm_file, tmp_path):
    whole, broken = tmp_path / "whole", tmp_path / "broken"
    assert evolve(worm_file, "--out", whole, "--generations", 5, *RUN).returncode == 0
    assert evolve(worm_file, "--out", broken, "--generations", 3, *RUN).returncode == 0
    # A kill after generation 3's line went out and before its checkpoint came, then one in the
    # middle of the next line.
    with open(broken / "history.jsonl", "ab") as f:
        f.write(b'{"generation":4,"best":99.0,"mean":1.0,"fitness":[99.0,1,1,1,1]}\n')
        f.write(b'{"generation":5,"best":7')
    resumed = evolve(worm_file, "--out", broken, "--resume", "--generations", 5, "--workers", 1)
    assert resumed.returncode == 0, resumed.stderr
    assert files(broken) == files(whole)


def test_a_history_shorter_than_its_checkpoint_says_is_refused_in_one_line(worm_file, tmp_path):
    out = tmp_path / "run"
    assert evolve(worm_file, "--out", out, "--generations", 2, *RUN).returncode == 0
    lines = out / "history.jsonl"
    size = lines.stat().st_size
    lines.write_bytes(lines.read_bytes()[:size - 10])
    refused = evolve(worm_file, "--out", out, "--resume", "--generations", 3)
    assert refused.returncode == 2
    assert refused.stderr == (f"error: {lines} holds {size - 10} bytes, its checkpoint says "
                              f"{size}: it was cut short or replaced\n")


def test_a_checkpoint_of_the_old_contact_physics_is_refused_in_one_line_and_left_alone(
        worm_file, tmp_path):
    out = tmp_path / "old"
    assert evolve(worm_file, "--out", out, "--generations", 2, *RUN).returncode == 0
    checkpoint = json.loads((out / "checkpoint.json").read_text())
    (out / "checkpoint.json").write_text(json.dumps({**checkpoint, "version": 3}))
    before = files(out)
    refused = evolve(worm_file, "--out", out, "--resume", "--generations", 4)
    assert refused.returncode == 2
    assert refused.stderr.count("\n") == 1, refused.stderr
    assert "checkpoint version 3 is not supported" in refused.stderr
    assert "evolve again" in refused.stderr
    assert files(out) == before


def test_the_summaries_fall_behind_by_at_most_an_8th_of_the_run():
    done = [g for g in range(1, 5000) if runfiles.summary_due(g)]
    assert done[:16] == list(range(1, 17))
    behind = max(later - earlier for earlier, later in zip(done, done[1:]) if earlier >= 16)
    assert all(later - earlier <= max(earlier // 8, 1) for earlier, later in zip(done, done[1:]))
    assert behind == 512
    # A bounded share: over any doubling of the run, 8 rewrites.
    assert sum(1 for g in done if 1024 <= g < 2048) == 8


def test_the_summaries_are_complete_when_a_run_ends_between_their_rewrites(worm_file, tmp_path):
    out = tmp_path / "run"
    assert not runfiles.summary_due(67)
    assert evolve(worm_file, "--out", out, "--generations", 67, "--population", 4,
                  "--seconds", 0.05, "--hidden", 2, "--workers", 1).returncode == 0
    assert len(json.loads((out / "history.json").read_text())["fitness"]) == 67

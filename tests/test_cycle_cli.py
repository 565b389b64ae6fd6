"""`python -m creeper_addon cycle`, run as a user runs it: CYCLE.json, the one-line summary, and
one-line refusals with exit code 2 that leave no file behind."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from creeper_addon.controller import CLOCK_SCALE, N_FUNCTIONS, N_PARAMS, n_inputs
from creeper_addon.codes import encode
from creeper_addon.genome import load_genome, make_genome, save_genome
from creeper_addon.model import read_model
from creeper_addon.settings import EvolveSettings

ROOT = Path(__file__).parent.parent
QUADRUPED = str(ROOT / "models" / "quadruped.txt")
BIPED = str(ROOT / "models" / "biped.txt")
PHASES = np.pi * np.array([0, 0.5, 1, 1.5, 1, 1.5, 0, 0.5])
"""Left legs against right, each knee a quarter period behind its hip (the file's muscle order)."""


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "creeper_addon", *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, **kw)


def clock_genome(model, period, amplitude):
    """A genome whose output neurons are eq. 13 clocks that ignore their inputs: muscle m changes
    by amplitude·sin(2πt/period + PHASES[m]) per control step, a drive of a known period."""
    n_in, muscles, hidden = n_inputs(model), model.n_muscles, 1
    clock = (N_FUNCTIONS - 1) * (1 << 16) // N_FUNCTIONS + 1        # function choice: eq. 13
    frequency = 2 * math.pi / period / (0.63 * CLOCK_SCALE)          # eq. 13's 0.63·f·t
    phase = (PHASES / math.pi - 0.5 + 1) % 2 - 1                      # sin(x) = cos(x - π/2)
    params = np.stack([np.full(muscles, clock), encode(np.zeros(muscles)),
                       encode(np.full(muscles, amplitude)), encode(phase),
                       encode(np.full(muscles, frequency))], axis=1)
    genes = np.concatenate([np.full(hidden * (n_in + N_PARAMS) + muscles * hidden, 1 << 15),
                            params.ravel()])
    return make_genome(model, genes, hidden, settings=EvolveSettings(seconds=30.0).to_dict())


@pytest.fixture(scope="module")
def walking(tmp_path_factory):
    path = tmp_path_factory.mktemp("genomes") / "walk.json"
    save_genome(clock_genome(read_model(QUADRUPED)[0], 0.8, 0.15), path)
    return path


def test_cycle_writes_a_loop_and_prints_its_figures(tmp_path, walking):
    out = tmp_path / "cycle.json"
    r = run("cycle", QUADRUPED, "--genome", walking, "--out", out)
    assert r.returncode == 0, r.stderr
    cycle = json.loads(out.read_text())
    assert cycle["format"] == "creeper-cycle" and cycle["fps"] == 30
    assert cycle["period_s"] == pytest.approx(0.8, abs=1 / 30)
    frames = np.array(cycle["frames"])
    assert len(frames) == len(cycle["root"]) == cycle["frame_count"] + 1
    assert np.array_equal(frames[0], frames[-1])
    line = r.stdout.strip()
    assert "\n" not in line and line.startswith("quadruped: period ")
    for figure in (f"{cycle['period_s']:.3f} s", f"{cycle['period_frames']:.2f} frames",
                   f"stride {cycle['stride_m']:.3f} m", f"speed {cycle['speed_m_s']:.3f} m/s",
                   f"closure error {cycle['closure_error_pct']:.2f}%",
                   f"its heights repeat every {cycle['heights_period_s']:.3f} s",
                   f"its touch sensors every {cycle['touch_period_s']:.3f} s"):
        assert figure in line


def test_cycle_strides_and_fps_set_the_loops_length(tmp_path, walking):
    out = tmp_path / "cycle.json"
    r = run("cycle", QUADRUPED, "--genome", walking, "--strides", 2, "--fps", 24, "--out", out)
    assert r.returncode == 0, r.stderr
    cycle = json.loads(out.read_text())
    assert cycle["strides"] == 2
    assert cycle["frame_count"] == round(2 * cycle["period_s"] * 24)


@pytest.mark.parametrize("args, message", [
    (["--seconds", "0.3"], "shorter than two"),
    (["--strides", "0"], "strides must be a whole number from 1"),
    (["--warmup", "-1"], "warm-up must be a number >= 0"),
    (["--warmup", "30"], "evolved in trials of 30 s, no longer than the warm-up of 30 s"),
])
def test_cycle_refuses_in_one_line_and_writes_nothing(tmp_path, walking, args, message):
    out = tmp_path / "cycle.json"
    r = run("cycle", QUADRUPED, "--genome", walking, *args, "--out", out)
    assert r.returncode == 2 and message in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()


def test_cycle_refuses_a_creature_that_falls(tmp_path):
    genome = tmp_path / "tumble.json"
    save_genome(clock_genome(read_model(QUADRUPED)[0], 0.8, 0.3), genome)
    r = run("cycle", QUADRUPED, "--genome", genome, "--out", tmp_path / "cycle.json")
    assert r.returncode == 2 and "falls over" in r.stderr and str(genome) in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "cycle.json").exists()


def test_cycle_refuses_a_genome_of_another_creature_before_simulating(walking):
    r = run("cycle", BIPED, "--genome", walking)
    assert r.returncode == 2 and "quadruped" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_cycle_refuses_an_out_it_cannot_write_before_simulating(tmp_path, walking):
    r = run("cycle", QUADRUPED, "--genome", walking, "--out", tmp_path / "no" / "cycle.json")
    assert r.returncode == 2 and "cannot write cycle" in r.stderr


def test_the_gait_bench_tabulates_each_champions_walk_cycle(walking, tmp_path, capsys):
    from creeper_addon import gaitbench
    model = read_model(QUADRUPED)[0]
    looped = gaitbench.cycle_figures(model, load_genome(walking, model))
    assert looped["cycle_refused"] is None
    assert looped["period_s"] == pytest.approx(0.8, abs=1 / 30)
    assert looped["speed_m_s"] == pytest.approx(looped["stride_m"] / looped["period_s"])
    assert 0 <= looped["closure_error_pct"] <= 10
    # The independent estimates, as frames from the period at the nearest multiple.
    assert abs(looped["heights_miss_frames"]) <= 1 and abs(looped["touch_miss_frames"]) <= 1
    # A real bench run: a two-generation champion of a worm has no stride, and says why.
    worm = tmp_path / "worm.txt"
    worm.write_text("name worm\npoint 0 0\npoint 0.3 0.15\npoint 0.6 0\npoint 0.3 0.4\n"
                    "line 0 1\nline 1 2\nline 1 3\nmuscle 0 3\nmuscle 2 3\n")
    assert gaitbench.main(["--models", str(worm), "--seeds", "1", "--generations", "2",
                           "--population", "4", "--seconds", "4", "--workers", "1",
                           "--sine", "0", "--no-timing", "--json"]) == 0
    row, = json.loads(capsys.readouterr().out)["runs"]
    assert row["period_s"] is None and "worm" in row["cycle_refused"]
    assert "\n" not in row["cycle_refused"]
    table = gaitbench._table([{**row, **looped}, row], 2, 4, 4.0, 0)
    assert "period s stride m    m/s closure %   Δh fr   Δt fr" in table
    assert (f"{looped['period_s']:7.3f} {looped['stride_m']:7.3f} {looped['speed_m_s']:6.3f} "
            f"{looped['closure_error_pct']:8.2f} {looped['heights_miss_frames']:+7.2f} "
            f"{looped['touch_miss_frames']:+7.2f}") in table
    assert f"no walk cycle for worm seed 1: {row['cycle_refused']}" in table

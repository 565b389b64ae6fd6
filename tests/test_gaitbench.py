"""bench --gait's columns: ten seeds unless told fewer, each champion's speed, worst tilt and
falls on fresh terrain, and the bench's own wall and CPU time."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from creeper_addon import gaitbench
from creeper_addon.controller import network_for
from creeper_addon.evaluation import terrain_seed
from creeper_addon.genome import load_genome
from creeper_addon.model import read_model
from creeper_addon.settings import EvolveSettings
from creeper_addon.simulate import rollout
from creeper_addon.terrain import random_terrain

WORM = Path(__file__).parent / "worm.txt"
# Drawn leaning far past its base: gravity tips it over whatever its muscle does.
TOWER = ("name tower\npoint 0 0\npoint 0.2 0\npoint 0.7 0.8\npoint 0.4 0.4\n"
         "line 0 1\nline 0 3\nline 1 3\nline 3 2\nline 0 2\nmuscle 1 2\n")
QUICK = ["--generations", "1", "--population", "4", "--seconds", "0.5", "--workers", "1",
         "--sine", "0", "--no-timing"]


def bench(capsys, *args):
    assert gaitbench.main([*map(str, args), *QUICK]) == 0
    return capsys.readouterr().out


def test_the_bench_runs_ten_seeds_unless_told_fewer(capsys):
    result = json.loads(bench(capsys, "--models", WORM, "--walk-seconds", "0.5", "--json"))
    assert [r["seed"] for r in result["runs"]] == list(range(1, 11))
    result = json.loads(bench(capsys, "--models", WORM, "--walk-seconds", "0.5", "--seeds", 3,
                              "--json"))
    assert [r["seed"] for r in result["runs"]] == [1, 2, 3]


def mass_weighted_turn(points, drawn, mass):
    """Radians: the rotation that best maps the drawn shape onto `points`, both about their
    centre of mass (the closed-form 2D Procrustes angle)."""
    def about_centre(p):
        return p - (p * mass[:, None]).sum(axis=0) / mass.sum()

    d, p = about_centre(drawn), about_centre(points)
    across = (mass * (d[:, 0] * p[:, 1] - d[:, 1] * p[:, 0])).sum()
    along = (mass * (d[:, 0] * p[:, 0] + d[:, 1] * p[:, 1])).sum()
    return math.atan2(across, along)


def test_speed_and_worst_tilt_are_the_champions_on_the_fresh_terrains(tmp_path, capsys):
    seconds = 3.0
    row, = json.loads(bench(capsys, "--models", WORM, "--seeds", 1, "--walk-seconds", seconds,
                            "--out", tmp_path, "--json"))["runs"]
    model = read_model(WORM)[0]
    genome = load_genome(tmp_path / "worm-seed1" / "best.json", model)
    settings = EvolveSettings(seconds=seconds)
    terrains = [random_terrain(settings.terrain, terrain_seed(1, gaitbench.FRESH_GENERATION, k))
                for k in range(gaitbench.FRESH_TERRAINS)]
    walk = rollout(model, network_for(model, np.tile(genome.genes, (len(terrains), 1)),
                                      genome.hidden),
                   terrains, seconds, settings.physics, settings.control, record_fps=10,
                   fall_angle=settings.fall_angle)
    assert row["body_speed"] == pytest.approx(walk.travel.mean() / seconds / 0.6, rel=1e-9)
    turns = [abs(mass_weighted_turn(frame[k], model.points, model.mass))
             for frame in walk.frames for k in range(len(terrains))]
    assert row["worst_tilt_deg"] == pytest.approx(math.degrees(max(turns)), abs=0.5)
    assert row["falls"] == 0 and row["worst_tilt_deg"] < 30


def test_a_creature_that_topples_shows_its_falls_and_a_tilt_past_the_fall_angle(tmp_path,
                                                                               capsys):
    tower = tmp_path / "tower.txt"
    tower.write_text(TOWER)
    out = bench(capsys, "--models", tower, "--seeds", 1, "--walk-seconds", 3)
    header, row = [line for line in out.splitlines() if line.startswith(("creature", "tower "))]
    assert header.split()[5:8] == ["BL/s", "tilt°", "falls"]
    speed, tilt, falls = row.split()[4:7]
    # It falls (by its upper half on the ground, or by the tilt test), its trial ending there:
    # the worst tilt is the one it fell with.
    assert float(tilt) > 30 and falls == str(gaitbench.FRESH_TERRAINS)
    summary, = [line for line in out.splitlines() if line.startswith("tower: ")]
    assert summary.startswith("tower: of 1 seeds, 0 >= 5, 0 >= 10 body lengths")
    assert f"{float(speed):.3f} body lengths/s, worst tilt {tilt}°" in summary


def test_the_bench_reports_its_own_wall_and_cpu_time(capsys):
    result = json.loads(bench(capsys, "--models", WORM, "--seeds", 2, "--walk-seconds", "0.5",
                              "--json"))
    spent = result["bench"]
    assert spent["wall_s"] > 0 and spent["cpu_s"] >= sum(r["cpu_s"] for r in result["runs"]) > 0
    assert set(spent) == {"wall_s", "cpu_s", "load_start", "load_end"}
    text = bench(capsys, "--models", WORM, "--seeds", 1, "--walk-seconds", "0.5")
    assert text.splitlines()[-1].startswith("this bench: ") and " s CPU (1 worker, " in text


@pytest.mark.parametrize("seconds", ["0", "4000"])
def test_a_test_walk_too_short_or_too_long_is_refused(capsys, seconds):
    assert gaitbench.main(["--models", str(WORM), "--walk-seconds", seconds, *QUICK]) == 2
    assert capsys.readouterr().err.startswith(f"error: --walk-seconds {seconds}: a test walk")

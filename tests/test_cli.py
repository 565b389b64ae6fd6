"""The engine's command line (docs/formats.md, The command line), run as a user runs it."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
BIPED = str(ROOT / "models" / "biped.txt")
CRAWLER = str(ROOT / "models" / "crawler.txt")
FLATFOOT = str(ROOT / "tests" / "cycle_creatures" / "flatfoot-biped.txt")
"""The biped on flat feet: one of them stays down while a random network kicks."""


def run(*args, **kw):
    return subprocess.run([sys.executable, "-m", "creeper_addon", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, **kw)


def test_validate_summarises_a_good_model():
    r = run("validate", BIPED)
    assert r.returncode == 0 and "biped" in r.stdout and "muscles" in r.stdout


def test_a_name_the_terminal_cannot_show_is_escaped(tmp_path):
    """A farm node logging in ASCII (or cp1252) still gets the summary, not a traceback."""
    model = tmp_path / "bird.txt"
    model.write_text(Path(BIPED).read_text().replace("name biped", "name pájaro"))
    r = run("validate", str(model), env={**os.environ, "PYTHONIOENCODING": "ascii"})
    assert r.returncode == 0 and r.stdout.startswith("p\\xe1jaro: 7 points"), r.stderr


def test_validate_reports_file_and_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("point 0 0\npoint 1 0\nline 0 7\n")
    r = run("validate", str(bad))
    assert r.returncode == 2
    assert r.stderr.strip() == f"{bad}:3: line 0 refers to point 7, but the points are numbered 0 to 1"


def test_simulate_writes_a_trajectory(tmp_path):
    out = tmp_path / "traj.json"
    r = run("simulate", BIPED, "--seconds", "2", "--fps", "25", "--terrain", "rough", "--seed", "3",
            "--out", str(out))
    assert r.returncode == 0, r.stderr
    traj = json.loads(out.read_text())
    assert traj["fps"] == 25 and len(traj["frames"]) == 51
    assert len(traj["frames"][0]) == 2 * len(traj["names"]) == 14
    assert len(traj["touch"]) == 51 and set(sum(traj["touch"], [])) <= {0, 1}
    assert traj["terrain"][0][0] < 0 < traj["terrain"][-1][0]
    assert isinstance(traj["distance"], float) and isinstance(traj["fitness"], float)
    again = tmp_path / "again.json"
    run("simulate", BIPED, "--seconds", "2", "--fps", "25", "--terrain", "rough", "--seed", "3",
        "--out", str(again))
    assert again.read_text() == out.read_text()


@pytest.fixture(scope="module")
def evolved(tmp_path_factory):
    """best.json of a short real run of the biped, 2 s trials."""
    out = tmp_path_factory.mktemp("evolved")
    r = run("evolve", BIPED, "--out", str(out), "--population", "6", "--generations", "2",
            "--seconds", "2", "--seed", "3", "--workers", "1")
    assert r.returncode == 0, r.stderr
    return out / "best.json"


def test_simulate_genome_replays_the_trial_evolution_scored(evolved, tmp_path):
    genome = json.loads(evolved.read_text())
    out = tmp_path / "traj.json"
    r = run("simulate", BIPED, "--genome", str(evolved), "--out", str(out))
    assert r.returncode == 0 and r.stderr == "", r.stderr
    traj = json.loads(out.read_text())
    # Its own trial: 2 s on the terrain its fitness was scored on, so the same fitness.
    assert len(traj["frames"]) == 2 * 30 + 1
    assert traj["fitness"] == pytest.approx(genome["fitness"], abs=1e-12)
    fall = (f", fell after {traj['fell_at']:.2f} s" if traj["fell"] else ", did not fall")
    assert r.stdout.strip() == (
        f"biped: 61 frames at 30 fps, centre of mass moved {traj['distance']:+.3f} m in 2 s; "
        f"fitness {traj['fitness']:.3f}{fall} (evolution scored it {genome['fitness']:.3f} on "
        f"this trial); wrote {out}")
    # Another length or terrain is another trial: no claim about evolution's score then.
    r = run("simulate", BIPED, "--genome", str(evolved), "--seconds", "1", "--terrain", "flat")
    assert r.returncode == 0 and " in 1 s; fitness " in r.stdout
    assert "evolution scored" not in r.stdout


def test_simulate_says_whether_and_when_a_genome_fell(evolved, tmp_path):
    genome = json.loads(evolved.read_text())
    genome["settings"]["fall_angle"] = 0.5      # any sway is a fall
    strict = tmp_path / "strict.json"
    strict.write_text(json.dumps(genome))
    out = tmp_path / "traj.json"
    r = run("simulate", BIPED, "--genome", str(strict), "--out", str(out))
    traj = json.loads(out.read_text())
    assert r.returncode == 0 and traj["fell"] is True and 0 < traj["fell_at"] < 2
    assert f", fell after {traj['fell_at']:.2f} s" in r.stdout
    genome["settings"]["fall_angle"] = 0        # no fall rule: neither
    strict.write_text(json.dumps(genome))
    r = run("simulate", BIPED, "--genome", str(strict), "--out", str(out))
    assert json.loads(out.read_text())["fell_at"] is None
    assert "fell" not in r.stdout and "did not fall" not in r.stdout


def test_flags_a_genome_makes_moot_say_so(evolved):
    r = run("simulate", BIPED, "--genome", str(evolved), "--hidden", "16", "--seed", "5")
    assert r.returncode == 0
    assert r.stderr.splitlines() == [
        "note: --hidden 16 is not used: the genome brings its own network, of 8 hidden neurons",
        "note: --seed 5 is not used: the genome replays its own trial's terrain; add --terrain "
        "rough to walk the random terrain of seed 5"]
    r = run("simulate", BIPED, "--genome", str(evolved), "--seed", "5", "--terrain", "rough")
    assert r.returncode == 0 and r.stderr == ""
    r = run("simulate", BIPED, "--genome", str(evolved), "--seed", "5", "--terrain", "flat")
    assert r.returncode == 0 and r.stderr == ("note: --seed 5 is not used: the genome brings its "
                                              "own network, and --terrain flat is not random\n")


def test_simulate_passes_gravity_and_drag_to_the_physics(tmp_path):
    """Without gravity nothing pulls the biped's centre of mass down (the ground only pushes up);
    with it, the biped sags or falls. Drag changes how its random kicking moves it."""
    import numpy as np
    from creeper_addon.model import read_model
    mass = read_model(BIPED)[0].mass

    def centre_height(*flags):
        out = tmp_path / "t.json"
        r = run("simulate", BIPED, "--seconds", "1", "--seed", "4", *flags, "--out", str(out))
        assert r.returncode == 0, r.stderr
        y = np.array(json.loads(out.read_text())["frames"])[:, 1::2]
        return y @ mass / mass.sum()

    floating = centre_height("--gravity", "0", "--drag", "0")
    assert floating.min() >= floating[0] - 1e-9
    assert centre_height()[-1] < floating[0] - 0.01
    assert not np.array_equal(centre_height("--gravity", "0", "--drag", "20"), floating)


def test_flat_ground_lies_under_a_creature_drawn_far_from_the_origin(tmp_path):
    lines = Path(CRAWLER).read_text().splitlines()
    far = tmp_path / "far.txt"
    far.write_text("\n".join(f"point {float(w[1]) - 3000} {' '.join(w[2:])}"
                             if (w := line.split()) and w[0] == "point" else line
                             for line in lines) + "\n")
    out = tmp_path / "t.json"
    r = run("simulate", str(far), "--terrain", "flat", "--seconds", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    traj = json.loads(out.read_text())
    assert traj["terrain"][0][0] <= -3000 - 20 and traj["terrain"][-1][0] >= -3000 + 420
    assert {y for _, y in traj["terrain"]} == {0.0}


def test_an_anchored_creature_drawn_below_the_ground_is_refused(tmp_path):
    """Fixed points keep a creature where it is drawn, so a movable point below the ground would
    start inside it; one with no fixed point is set down on the ground instead."""
    hanging = tmp_path / "hanging.txt"
    hanging.write_text("point 0 0 fixed\npoint 0.3 -0.8\nline 0 1\n")
    r = run("simulate", str(hanging), "--terrain", "flat", "--seconds", "0.1")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 2   # + no-muscle warning
    assert r.stderr.strip().endswith("point 1 is drawn below flat (y = -0.8 m, the ground 0 m), "
                                     "and the creature's fixed points keep it where it is drawn: "
                                     "draw it above the ground")
    hanging.write_text("point 0 0\npoint 0.3 -0.8\nline 0 1\n")
    assert run("simulate", str(hanging), "--terrain", "flat", "--seconds", "0.1").returncode == 0
    # Drawn on a sloped ground, where interpolation puts the ground a rounding above them.
    slope = tmp_path / "slope.json"
    slope.write_text('{"points": [[-3, -1], [3, 1]]}')
    hanging.write_text("point 0 1.3 fixed\npoint -0.3 -0.1\npoint 0.6 0.2\nline 0 1\nline 0 2\n"
                       "muscle 1 2\n")
    r = run("simulate", str(hanging), "--terrain", str(slope), "--seconds", "0.1", "--out",
            str(tmp_path / "t.json"))
    assert r.returncode == 0, r.stderr
    start = json.loads((tmp_path / "t.json").read_text())["frames"][0]
    assert start == pytest.approx([0, 1.3, -0.3, -0.1, 0.6, 0.2], abs=1e-6)


def test_a_ground_that_does_not_reach_under_the_creature_is_refused(tmp_path):
    ground = tmp_path / "beside.json"
    ground.write_text(json.dumps({"points": [[1, 0], [10, 0]]}))
    out = tmp_path / "t.json"
    r = run("simulate", BIPED, "--terrain", str(ground), "--out", str(out))
    assert r.returncode == 2 and not out.exists()
    assert "beside.json covers x = 1 to 10 m, but the creature's points span" in r.stderr


@pytest.mark.parametrize("args,message", [
    (["simulate", "nope.txt"], "nope.txt: cannot read model"),
    (["simulate", BIPED, "--seconds", "-3"], "seconds must be a number > 0"),
    (["simulate", BIPED, "--terrain", "nowhere.json"], "nowhere.json: cannot read terrain"),
    (["simulate", BIPED, "--terrain", "bumpy"], "a terrain is flat (level under the creature), "
     "rough (random, from the seed) or a FILE"),
    (["simulate", BIPED, "--genome", "nowhere.json"], "nowhere.json: cannot read genome"),
    (["simulate", BIPED, "--gravity", "nan"], "gravity must be a number"),
    (["simulate", BIPED, "--seed", "-1"], "seed must be a whole number from 0"),
    (["simulate", BIPED, "--seconds", "1e9"], "seconds must be a number > 0 and <= 3600"),
    (["simulate", BIPED, "--hidden", "100000000"], "hidden must be a whole number from 1 to 4096"),
    (["simulate", BIPED, "--seconds", "3600", "--fps", "1000"], "frames; at most 1,000,000"),
    (["simulate", BIPED, "--seconds", "0.001"], "--seconds 0.001 is shorter than one time step"),
    (["simulate", BIPED, "--out", ""], "--out '': cannot write trajectory: the name is empty"),
    (["simulate", BIPED, "--out", "nowhere/t.json"], "cannot write trajectory: there is no folder"),
    (["simulate", BIPED, "--out", "/dev/null"],
     "--out '/dev/null': cannot write trajectory: not a regular file"),
    (["simulate", BIPED, "--out", "models"], "--out 'models': cannot write trajectory: it is a "
                                             "folder"),
    (["evolve", BIPED, "--out", "run", "--energy-weight", "1.7e308"],
     "energy_weight must be a number from 0 to 1000"),
    (["evolve", BIPED, "--out", "run", "--seconds", "0.001"],
     "seconds must be a number from 0.00555556"),
    (["frobnicate"], "invalid choice"),
    (["evolve", BIPED, "--out", "run", "--js"], "unrecognized arguments: --js"),
    (["bench", "--gait", "--gen", "1"], "unrecognized arguments: --gen"),
])
def test_bad_arguments_exit_2_with_a_message_and_no_traceback(args, message):
    r = run(*args)
    assert r.returncode == 2
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr + r.stdout


def test_without_numpy_the_command_line_says_so_in_one_line():
    """-S leaves site-packages, and numpy with them, off the path."""
    r = subprocess.run([sys.executable, "-S", "-m", "creeper_addon", "--help"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr == "error: numpy is not installed (pip install numpy)\n"


def test_every_option_says_what_it_does_and_its_default():
    from creeper_addon import cli, gaitbench
    parsers = dict(cli.build_parser()._subparsers._group_actions[0].choices)
    parsers["bench --gait"] = gaitbench._parser()
    for name, parser in parsers.items():
        for action in parser._actions:
            if action.dest == "help":
                continue
            text = (action.help or "") % {"default": action.default}
            assert text, f"{name} {action.option_strings or action.dest} has no help"
            if action.option_strings and action.default not in (None, False):
                assert "default" in text, f"{name} {action.option_strings} hides its default"
    assert "(default 10, or the genome's trial length)" in " ".join(
        run("simulate", "--help").stdout.split())


def test_files_a_command_cannot_use_exit_2_with_a_message(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text('{"points": [[-1, 0], [1, 0]], "x": ' + "[" * 100_000 + "]" * 100_000 + "}")
    r = run("simulate", BIPED, "--terrain", str(deep))
    assert r.returncode == 2
    assert r.stderr.strip() == f"{deep}: not a terrain file (nested too deeply)"
    huge = tmp_path / "huge.json"
    huge.write_text('{"points": [[-1, 0], [1' + "0" * 400 + ', 0]]}')
    r = run("simulate", BIPED, "--terrain", str(huge))
    assert r.returncode == 2
    assert r.stderr.strip() == f"{huge}: point 1 is not a pair of finite numbers"

    r = run("evolve", CRAWLER, "--out", str(tmp_path / "run"), "--population", "4",
            "--generations", "1", "--seconds", "1")
    assert r.returncode == 0, r.stderr
    genome = json.loads((tmp_path / "run" / "best.json").read_text())
    genome["settings"]["physics"]["dt"] = 1e-300
    (tmp_path / "g.json").write_text(json.dumps(genome))
    r = run("simulate", CRAWLER, "--genome", str(tmp_path / "g.json"))
    assert r.returncode == 2 and "time step 1e-300 s must be in [1e-05, 0.05]" in r.stderr
    checkpoint = tmp_path / "run" / "checkpoint.json"
    d = json.loads(checkpoint.read_text())
    d["generation"] = "huge"
    checkpoint.write_text(json.dumps(d).replace('"huge"', "9" * 5000))
    r = run("evolve", CRAWLER, "--out", str(tmp_path / "run"), "--resume")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert r.stderr == (f"error: {checkpoint}: not a valid checkpoint file (a number too long "
                        "to read)\n")

    far = tmp_path / "far.txt"
    far.write_text("point 5000 1\npoint 5000.2 0\npoint 4999.8 0\nline 0 1\nline 0 2\n"
                   "muscle 1 2\n")
    r = run("evolve", str(far), "--out", str(tmp_path / "far"))
    assert r.returncode == 2 and not (tmp_path / "far").exists()
    assert ("the random terrain covers x = -20 to 420 m, but the creature's points span "
            "x = 4999.8 to 5000.2 m: draw it near x = 0") in r.stderr


@pytest.mark.parametrize("command", [["simulate", BIPED, "--seconds", "0.1"],
                                     ["evolve", BIPED, "--population", "4", "--seconds", "1",
                                      "--json"]])
def test_a_reader_that_closes_stdout_stops_the_command_quietly(command, tmp_path):
    """`… | true` or `… | head -1`: the reader gone, the command stops (130)."""
    evolving = command[0] == "evolve"
    if evolving:
        command += ["--out", str(tmp_path / "run")]
    child = subprocess.Popen([sys.executable, "-m", "creeper_addon", *command], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if evolving:
        child.stdout.readline()     # simulate writes its one line at the end
    child.stdout.close()
    err = child.stderr.read()
    assert child.wait(timeout=60) == 130 and "Traceback" not in err and "Broken pipe" not in err


@pytest.mark.parametrize("args", [["--population", "2.5"], ["--seconds", "0"]])
def test_bad_input_with_stdout_gone_still_exits_2_and_says_why_on_stderr(args, tmp_path):
    child = subprocess.Popen([sys.executable, "-m", "creeper_addon", "evolve", BIPED, "--out",
                              str(tmp_path / "run"), "--json", *args], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    child.stdout.close()
    err = child.stderr.read()
    assert child.wait(timeout=60) == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_evolve_in_json_mode_reports_bad_arguments_as_an_event(tmp_path):
    """The add-on reads stdout's JSON lines: a run that never starts still says why there."""
    r = run("evolve", BIPED, "--out", str(tmp_path / "run"), "--json", "--population", "2.5")
    assert r.returncode == 2 and not (tmp_path / "run").exists()
    event = json.loads(r.stdout)
    assert event["event"] == "error" and "invalid int value: '2.5'" in event["message"]


@pytest.mark.parametrize("stop", ["SIGTERM", "SIGINT"])
def test_simulate_stopped_by_sigterm_exits_130_and_writes_nothing(tmp_path, stop):
    import signal
    import time
    out = tmp_path / "t.json"
    # numpy's: the compiled backend simulates the 3000 s before the signal comes (and a stop
    # reaches a compiled rollout only once it returns).
    child = subprocess.Popen([sys.executable, "-m", "creeper_addon", "simulate", BIPED,
                              "--seconds", "3000", "--fps", "1", "--out", str(out),
                              "--backend", "numpy"], cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(3.0)                # well past start-up, inside the simulation
    child.send_signal(getattr(signal, stop))
    _, err = child.communicate(timeout=60)
    assert child.returncode == 130 and err.strip() == "stopped"
    assert list(tmp_path.iterdir()) == []


def test_simulate_scores_a_genome_as_its_evolution_would(tmp_path):
    """TRAJ "fitness" is eq. 14 as evolve scores a trial: with the run's fall rule (a fallen
    biped is credited the distance it made standing, pro rata) and energy weight."""
    import numpy as np
    from creeper_addon.controller import DEFAULT_HIDDEN, genome_length, n_inputs, network_for
    from creeper_addon.controller import random_genes
    from creeper_addon.settings import EvolveSettings
    from creeper_addon.genome import make_genome, save_genome
    from creeper_addon.model import read_model
    from creeper_addon.simulate import fitness, rollout, trial_score
    from creeper_addon.terrain import TerrainParams, random_terrain

    model, _ = read_model(BIPED)
    genes = random_genes(np.random.default_rng(5), 1,
                         genome_length(n_inputs(model), DEFAULT_HIDDEN, model.n_muscles))
    settings = EvolveSettings(seconds=3.0, fall_angle=30.0, energy_weight=0.01)
    save_genome(make_genome(model, genes[0], DEFAULT_HIDDEN, settings=settings.to_dict()),
                tmp_path / "g.json")
    ground = random_terrain(TerrainParams(), 77)
    (tmp_path / "ground.json").write_text(json.dumps(ground.to_json()))
    result = rollout(model, network_for(model, genes), [ground], 3.0, fall_angle=30.0)
    expected = float(fitness(*trial_score(model, result, 3.0), 0.01)[0])
    assert result.fell[0] and expected != result.travel[0] - 0.01 * result.energy[0]

    r = run("simulate", BIPED, "--genome", str(tmp_path / "g.json"), "--terrain",
            str(tmp_path / "ground.json"), "--seconds", "3", "--out", str(tmp_path / "t.json"))
    assert r.returncode == 0, r.stderr
    traj = json.loads((tmp_path / "t.json").read_text())
    assert traj["fitness"] == expected and traj["fell"] is True
    # distance and energy are the whole trial's; the fitness counted neither after the fall.
    assert traj["distance"] == float(result.travel[0])
    assert traj["energy"] == float(result.spent[0]) > result.energy[0]

    moved = tmp_path / "moved.txt"
    moved.write_text(Path(BIPED).read_text().replace("point  0.000  0.450 2.00",
                                                     "point  0.000  0.460 2.00"))
    r = run("simulate", str(moved), "--genome", str(tmp_path / "g.json"), "--seconds", "1")
    assert r.returncode == 0
    assert "differs in shape or settings, so the gait may not replay as evolved" in r.stderr
    renamed = tmp_path / "renamed.txt"
    renamed.write_text(Path(BIPED).read_text().replace("name biped", "name rex"))
    r = run("simulate", str(renamed), "--genome", str(tmp_path / "g.json"), "--seconds", "1")
    assert r.returncode == 0 and r.stderr == ""
    # A name no model file can hold (a lone surrogate is valid JSON) is no rename: a warning.
    genome = json.loads((tmp_path / "g.json").read_text())
    genome["model"]["name"] = "\ud800"
    (tmp_path / "odd.json").write_text(json.dumps(genome))
    r = run("simulate", str(moved), "--genome", str(tmp_path / "odd.json"), "--seconds", "1")
    assert r.returncode == 0
    assert "differs in shape or settings, so the gait may not replay as evolved" in r.stderr


def test_a_trajectory_records_the_touch_sensors_of_each_frame(tmp_path):
    """TRAJ "touch" is the touch sensor of each point at each frame: checked against rollouts
    that stop at a frame's time with the network simulate draws from --seed (at 30 fps a frame
    falls on every sixth step), whose last state holds the sensors."""
    import numpy as np
    from creeper_addon.controller import DEFAULT_HIDDEN, genome_length, n_inputs, network_for
    from creeper_addon.controller import random_genes
    from creeper_addon.model import read_model
    from creeper_addon.simulate import rollout
    from creeper_addon.terrain import flat_terrain

    out = tmp_path / "t.json"
    r = run("simulate", FLATFOOT, "--seconds", "1", "--fps", "30", "--terrain", "flat", "--seed",
            "3", "--out", str(out))
    assert r.returncode == 0, r.stderr
    traj = json.loads(out.read_text())
    touch, frames = np.array(traj["touch"]), np.array(traj["frames"])
    assert touch.shape == (31, 11)
    feet = [4, 5, 6, 8, 9, 10]                   # ankles, heels and toes
    assert touch[1:, feet].any(axis=1).all(), "a foot is on the ground in every later frame"
    assert not touch[:, 0].any(), "the hip never is"
    model, _ = read_model(FLATFOOT)
    length = genome_length(n_inputs(model), DEFAULT_HIDDEN, model.n_muscles)
    for k in (3, 15, 30):
        network = network_for(model, random_genes(np.random.default_rng(3), 1, length))
        final = rollout(model, network, [flat_terrain(model)], k / 30).final
        assert np.array_equal(touch[k], final.touch[0].astype(int)), k
        assert frames[k] == pytest.approx(np.column_stack([final.x[0], final.y[0]]).ravel(),
                                          abs=1e-12)

"""Open-loop sine drives, the floor of issue 17: they swing each muscle's target length as a sine
about its drawn length, moving it no faster than a network may."""

import json
from pathlib import Path

import numpy as np
import pytest

from creeper_addon import gaitbench
from creeper_addon.model import read_model
from creeper_addon.settings import EvolveSettings
from creeper_addon.simulate import ControlParams, rollout
from creeper_addon.sine import SineDrive, random_drives, sine_baseline, sine_floor
from creeper_addon.terrain import flat_terrain

MODELS = Path(__file__).parent.parent / "models"


class Recorder:
    """Wraps a drive and keeps the targets rollout sets from its outputs."""

    def __init__(self, drive, rest, control):
        self.drive, self.rest, self.control = drive, rest, control
        self.target, self.times, self.targets = rest.copy(), [], []

    def forward(self, inputs, time_s):
        out = self.drive.forward(inputs, time_s)
        c = self.control
        self.target = np.clip(self.target + out * c.max_delta * self.rest,
                              c.min_ratio * self.rest, c.max_ratio * self.rest)
        self.times.append(time_s)
        self.targets.append(self.target.copy())
        return out


def test_a_slow_sine_drive_sets_each_target_on_its_sine_and_a_fast_one_as_fast_as_allowed():
    model = read_model(MODELS / "quadruped.txt")[0]
    control = ControlParams(max_delta=0.1)
    m = model.n_muscles
    rest = model.rest_length[model.muscle]
    amplitude = np.array([np.full(m, 0.2), np.full(m, 0.4)])
    hz = np.array([0.5, 3.0])
    phase = np.tile(np.linspace(0, 2 * np.pi, m, endpoint=False), (2, 1))
    rec = Recorder(SineDrive(amplitude, hz, phase, control), rest, control)
    rollout(model, rec, [flat_terrain()] * 2, 2.0, control=control)
    t = np.array(rec.times)[:, None]
    targets = np.array(rec.targets)             # (steps, 2, M)
    wanted = rest * (1 + amplitude[0] * np.sin(2 * np.pi * hz[0] * t + phase[0]))
    # 0.2 × 2π × 0.5 Hz / 20 Hz = 3% of a length per control step, within the 10% allowed:
    # on the sine from the second control step (the first moves at most 10% towards it).
    assert np.allclose(targets[2:, 0], wanted[2:], rtol=0, atol=1e-12 * rest.max())
    # 0.4 × 2π × 3 Hz / 20 Hz = 38% per step: it moves the 10% allowed, never more, both ways.
    steps = np.diff(targets[:, 1], axis=0) / rest
    assert np.abs(steps).max() <= 0.1 + 1e-12 and steps.max() > 0.0999 and steps.min() < -0.0999
    assert (targets[:, 1] >= 0.6 * rest - 1e-12).all() and (targets[:, 1] <= 1.4 * rest + 1e-12).all()


def test_the_sine_baseline_is_the_same_for_the_same_seed_and_drives_differ_by_seed():
    model = read_model(MODELS / "crawler.txt")[0]
    a, b = (sine_baseline(model, n=6, seconds=1.0, seed=s) for s in (4, 4))
    assert a.shape == (6,) and np.array_equal(a, b)
    assert not np.array_equal(a, sine_baseline(model, n=6, seconds=1.0, seed=5))
    drives = random_drives(np.random.default_rng(0), 1000, 3)
    assert 0 <= drives.amplitude.min() and drives.amplitude.max() <= 0.4
    assert 0.25 <= drives.omega.min() / (2 * np.pi) and drives.omega.max() / (2 * np.pi) <= 3.0


def test_a_sine_drive_of_zero_amplitude_leaves_the_creature_standing_where_it_was():
    model = read_model(MODELS / "quadruped.txt")[0]
    m = model.n_muscles
    still = SineDrive(np.zeros((1, m)), np.ones(1), np.zeros((1, m)))
    moved = rollout(model, still, [flat_terrain()], 2.0)
    held = rollout(model, None, [flat_terrain()], 2.0)
    assert np.array_equal(moved.final.motion, held.final.motion)


def test_the_floor_is_the_best_of_its_drives_in_body_lengths_under_the_run_settings():
    model = read_model(MODELS / "crawler.txt")[0]
    settings = EvolveSettings(seconds=1.0)
    floor = sine_floor(model, settings, n=5, seed=2)
    scored = sine_baseline(model, 5, 1.0, 2, settings.physics, settings.control,
                           settings.fall_angle)
    assert floor == {"drives": 5, "distance": scored.max(),
                     "body_lengths": scored.max() / model.body_length}


WORM_POINTS = ((0, 0), (0.3, 0.15), (0.6, 0), (0.3, 0.4))
WORM_LINES = """line 0 1
line 1 2
line 1 3
muscle 0 3
muscle 2 3
line 0 2 0.3
"""
QUICK = ["--seeds", "1", "--generations", "1", "--population", "4", "--seconds", "0.5",
         "--workers", "1", "--no-timing"]


def test_bench_gait_tabulates_a_folder_of_creatures_beside_their_sine_floor(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    for name, scale in (("worm", 1.0), ("big", 2.0)):
        points = "".join(f"point {x * scale:g} {y * scale:g}\n" for x, y in WORM_POINTS)
        (folder / f"{name}.txt").write_text(points + WORM_LINES)
    (folder / "notes.md").write_text("not a model")
    assert gaitbench.main(["--creatures", str(folder), "--sine", "3", "--json", *QUICK]) == 0
    runs = json.loads(capsys.readouterr().out)["runs"]
    assert [r["model"] for r in runs] == ["big", "worm"]          # every *.txt, by name
    settings = EvolveSettings(seconds=0.5)
    for r in runs:
        model = read_model(folder / f"{r['model']}.txt")[0]
        assert r["floor_body_lengths"] == sine_floor(model, settings, 3)["body_lengths"]
    assert gaitbench.main(["--creatures", str(folder), "--sine", "2", *QUICK]) == 0
    table = capsys.readouterr().out
    assert "floor BL" in table and "beat the floor" in table
    assert gaitbench.main(["--creatures", str(folder), "--sine", "0", "--json", *QUICK]) == 0
    assert all(r["floor_body_lengths"] is None
               for r in json.loads(capsys.readouterr().out)["runs"])


@pytest.mark.parametrize("args, message", [
    (["--creatures", "{tmp}/missing"], "--creatures {tmp}/missing: not a folder"),
    (["--creatures", "{tmp}"], "--creatures {tmp}: the folder holds no model files (*.txt)"),
    (["--sine", "-1"], "--sine -1: the floor needs 0 (none) or more drives"),
])
def test_bench_gait_refuses_a_folder_without_models_and_a_negative_floor(tmp_path, capsys,
                                                                        args, message):
    args = [a.format(tmp=tmp_path) for a in args]
    assert gaitbench.main([*args, *QUICK]) == 2
    assert capsys.readouterr().err == f"error: {message.format(tmp=tmp_path)}\n"


def test_bench_gait_runs_a_model_given_twice_once(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    worm = folder / "worm.txt"
    worm.write_text("".join(f"point {x:g} {y:g}\n" for x, y in WORM_POINTS) + WORM_LINES)
    assert gaitbench.main(["--models", str(worm), "--creatures", str(folder), "--sine", "0",
                           "--json", *QUICK]) == 0
    assert [r["model"] for r in json.loads(capsys.readouterr().out)["runs"]] == ["worm"]

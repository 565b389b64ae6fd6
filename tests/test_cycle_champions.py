"""Walk cycles of evolved champions that loop (tests/cycle_creatures/champions, each made by the
command its README gives): bundled creatures and creatures nobody tuned for. Each is checked to be
what evolution made of it under today's physics (its own trial replays to the fitness evolution
scored), then its loop keeps every promise: seamless, planted feet put, period that of the
heights within a frame (tests/test_cycle_period.py has the touch sensors' check on a body
that pitches on a clock of its own)."""

import glob
import importlib.util
import json
import os
import re
import subprocess
import sys

import pytest

from creeper_addon import cycle as cy
from creeper_addon.genome import load_genome, model_hash
from creeper_addon.model import read_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHAMPIONS = sorted(glob.glob(os.path.join(ROOT, "tests", "cycle_creatures", "champions", "*.json")))
MODELS = {model_hash(read_model(path)[0]): path
          for folder in ("models", "tests/creatures", "tests/cycle_creatures")
          for path in glob.glob(os.path.join(ROOT, folder, "*.txt"))}
"""Model files by the hash a genome records (two bipeds share a name: the bundled one and the
flat-footed one the biped champions were evolved on)."""

# The loop checks of test_cycle (importlib mode puts no test folder on sys.path).
_spec = importlib.util.spec_from_file_location(
    "creeper_test_cycle", os.path.join(ROOT, "tests", "test_cycle.py"))
_cycle_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_cycle_tests)
assert_loop = _cycle_tests.assert_loop
assert_period_agrees_with_the_heights = _cycle_tests.assert_period_agrees_with_the_heights

UNCONFIRMED = {"giant-regular"}
"""Champions whose loop neither estimate confirms, kept with a warning: the giant's steadiest
stretch (3.1-13.8 s of its 19 s, three strides of 3.15 s) repeats over 15% better for its size
than the whole recording, whose 3.20-s stride the heights confirmed (with 20-s recordings and
the whole recording preferred), but over those three strides the heights repeat every 3.22 s,
2.4 frames off, and its touch sensors never."""


def champion_recording(path):
    """(model, genome, recording) of a champion as walk_cycle records it."""
    model = read_model(MODELS[json.load(open(path))["model"]["hash"]])[0]
    genome = load_genome(path, model)
    return model, genome, cy.record(model, genome.controller(1), genome.physics, genome.control,
                                    cy.DEFAULT_WARMUP_S, cy.recording_seconds(genome),
                                    genome.fall_angle)


def champion(name):
    return os.path.join(ROOT, "tests", "cycle_creatures", "champions", name + ".json")


def test_the_champions_include_creatures_nobody_tuned_for():
    names = {json.load(open(path))["model"]["name"] for path in CHAMPIONS}
    bundled = {read_model(p)[0].name for p in glob.glob(os.path.join(ROOT, "models", "*.txt"))}
    assert len(names - bundled) >= 2 and names & bundled


@pytest.mark.parametrize("path", CHAMPIONS, ids=lambda p: os.path.basename(p)[:-5])
def test_an_evolved_champion_loops_seamlessly_at_a_period_an_independent_estimate_confirms(path):
    made_for = json.load(open(path))["model"]["hash"]
    replay = subprocess.run([sys.executable, "-m", "creeper_addon", "simulate", MODELS[made_for],
                             "--genome", path], cwd=ROOT, capture_output=True, text=True)
    assert replay.returncode == 0, replay.stderr
    scored = re.search(r"fitness (-?[\d.]+).*\(evolution scored it (-?[\d.]+)", replay.stdout)
    assert scored and scored[1] == scored[2], (
        f"{path} is no longer the champion its run made (physics changed?): make it again with "
        f"the command in tests/cycle_creatures/README.md: {replay.stdout}")
    model, genome, rec = champion_recording(path)
    cycle = cy.make_cycle(model, rec, fps=_cycle_tests.FPS)
    assert cycle.closure_error_pct <= cy.MAX_CLOSURE_PCT
    assert abs(cycle.stride_m) >= cy.MIN_STRIDE_SHARE * model.body_length
    assert cycle.planted.any()
    assert_loop(cycle, model)
    if os.path.basename(path)[:-5] in UNCONFIRMED:
        assert not cycle.confirmed_by() and "confirmed neither" in cycle.warning()
    else:
        assert_period_agrees_with_the_heights(cycle, rec)
    # What the command line and Blender bake: the same loop.
    again = cy.walk_cycle(model, genome, fps=_cycle_tests.FPS)
    assert (again.frames == cycle.frames).all() and again.period_s == cycle.period_s


def test_a_champion_whose_whole_walk_returns_only_after_many_steps_loops_its_stride():
    """The tripod's Walk-preset champion (150 generations): over 20 s on flat ground its pose
    comes back best after 9.6 s, a return that fits twice and holds two dozen steps, while for
    its first 6 s it repeats every 1.61 s; that stride is looped, at one stride per cycle and at
    two or three alike, and the heights and the touch sensors confirm it."""
    model, _, rec = champion_recording(champion("tripod-walk-150-seed1"))
    cycles = [cy.make_cycle(model, rec, strides=n, fps=_cycle_tests.FPS) for n in (1, 2, 3)]
    period = cycles[0].period_s
    assert period * _cycle_tests.FPS == pytest.approx(48.3, abs=1.0)
    for cycle in cycles:
        assert abs(cycle.period_s - period) * cycle.fps <= 1.0
        assert all(abs(miss) <= 1.0 for miss in cycle.period_misses())
        assert_loop(cycle, model)

"""Walk cycles of evolved champions that loop (tests/cycle_creatures/champions, each made by the
command its README gives): bundled creatures and creatures nobody tuned for. Each is checked to be
what evolution made of it under today's physics (its own trial replays to the fitness evolution
scored), then its loop keeps every promise: seamless, planted feet put, period that of the
heights within a frame."""

import glob
import importlib.util
import json
import os
import re
import subprocess
import sys

import pytest

from creeper_addon import cycle as cy
from creeper_addon.genome import load_genome
from creeper_addon.model import read_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHAMPIONS = sorted(glob.glob(os.path.join(ROOT, "tests", "cycle_creatures", "champions", "*.json")))
MODELS = {read_model(path)[0].name: path
          for folder in ("models", "tests/creatures", "tests/cycle_creatures")
          for path in glob.glob(os.path.join(ROOT, folder, "*.txt"))}

# The loop checks of test_cycle (importlib mode puts no test folder on sys.path).
_spec = importlib.util.spec_from_file_location(
    "creeper_test_cycle", os.path.join(ROOT, "tests", "test_cycle.py"))
_cycle_tests = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_cycle_tests)
assert_loop = _cycle_tests.assert_loop
assert_period_agrees_with_the_heights = _cycle_tests.assert_period_agrees_with_the_heights


def test_the_champions_include_creatures_nobody_tuned_for():
    names = {json.load(open(path))["model"]["name"] for path in CHAMPIONS}
    bundled = {read_model(p)[0].name for p in glob.glob(os.path.join(ROOT, "models", "*.txt"))}
    assert len(names - bundled) >= 2 and names & bundled


@pytest.mark.parametrize("path", CHAMPIONS, ids=lambda p: os.path.basename(p)[:-5])
def test_an_evolved_champion_loops_seamlessly_at_the_period_of_its_heights(path):
    name = json.load(open(path))["model"]["name"]
    replay = subprocess.run([sys.executable, "-m", "creeper_addon", "simulate", MODELS[name],
                             "--genome", path], cwd=ROOT, capture_output=True, text=True)
    assert replay.returncode == 0, replay.stderr
    scored = re.search(r"fitness (-?[\d.]+).*\(evolution scored it (-?[\d.]+)", replay.stdout)
    assert scored and scored[1] == scored[2], (
        f"{path} is no longer the champion its run made (physics changed?): make it again with "
        f"the command in tests/cycle_creatures/README.md: {replay.stdout}")
    model = read_model(MODELS[name])[0]
    genome = load_genome(path, model)
    seconds = min(cy.DEFAULT_SECONDS, genome.settings["seconds"] - cy.DEFAULT_WARMUP_S)
    rec = cy.record(model, genome.controller(1), genome.physics, genome.control,
                    cy.DEFAULT_WARMUP_S, seconds, genome.fall_angle)
    cycle = cy.make_cycle(model, rec, fps=_cycle_tests.FPS)
    assert cycle.closure_error_pct <= cy.MAX_CLOSURE_PCT
    assert abs(cycle.stride_m) >= cy.MIN_STRIDE_SHARE * model.body_length
    assert cycle.planted.any()
    assert_loop(cycle, model)
    assert_period_agrees_with_the_heights(cycle, rec)
    # What the command line and Blender bake: the same loop.
    again = cy.walk_cycle(model, genome, fps=_cycle_tests.FPS)
    assert (again.frames == cycle.frames).all() and again.period_s == cycle.period_s

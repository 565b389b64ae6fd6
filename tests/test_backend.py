"""The compiled backend against the numpy reference: the same trajectories, fitness, falls and style
measures for every bundled creature and every one of tests/creatures on rough terrain, with and
without self-collision; the same evolution with every style term on; results that never depend on
the batch; and an engine that runs where numba is absent."""

import glob
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from creeper_addon import backend
from creeper_addon.controller import DEFAULT_HIDDEN, genome_length, n_inputs, network_for, \
    random_genes
from creeper_addon.model import read_model
from creeper_addon.physics import PhysicsParams
from creeper_addon.simulate import ControlParams, trial_measures, trial_score, upper_points
from creeper_addon.style import StyleParams, StyleWatch, styled_fitness
from creeper_addon.terrain import TerrainParams, flat_terrain, random_terrain

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODELS = sorted(glob.glob(os.path.join(ROOT, "models", "*.txt")))
UNTUNED = sorted(glob.glob(os.path.join(ROOT, "tests", "creatures", "*.txt")))
"""Creatures nobody tuned for: the giant and the strider with self-collision once drifted apart
on the two backends where the bundled ones did not."""
needs_numba = pytest.mark.skipif(not backend.numba_available(),
                                 reason=f"numba backend unavailable: {backend.why_not_numba()}")
AGREE_M = 1e-9
"""Largest difference between the backends' positions the issue allows (they agree bit for bit
where numpy's tanh loop was found, see kernel_numba.EXACT_TANH)."""


def population(model, n, seed):
    genes = random_genes(np.random.default_rng(seed), n,
                         genome_length(n_inputs(model), DEFAULT_HIDDEN, model.n_muscles))
    terrains = [random_terrain(TerrainParams(bump_height=0.1), seed * 100 + k) for k in range(n)]
    return genes, terrains


def both(model, genes, terrains, seconds, physics=PhysicsParams(), **kw):
    control = ControlParams(max_delta=0.1)
    return [backend.rollout(model, network_for(model, genes), terrains, seconds, physics, control,
                            backend=name, **kw) for name in ("numpy", "numba")]


@needs_numba
@pytest.mark.parametrize("model_file", MODELS, ids=os.path.basename)
@pytest.mark.parametrize("self_collision", [False, True], ids=["", "self-collision"])
def test_every_bundled_creature_walks_the_same_10_s_on_rough_terrain_on_both_backends(
        model_file, self_collision):
    model, _ = read_model(model_file)
    n = 12 if not self_collision else 4
    genes, terrains = population(model, n, seed=3)
    reference, compiled = both(model, genes, terrains, 10.0,
                               PhysicsParams(self_collision=self_collision), record_fps=180,
                               fall_angle=60.0)
    assert compiled.frames.shape == reference.frames.shape == (1801, n, model.n_points, 2)
    assert_agree(model, reference, compiled, 10.0)


@needs_numba
@pytest.mark.parametrize("model_file", UNTUNED, ids=os.path.basename)
@pytest.mark.parametrize("self_collision", [False, True], ids=["", "self-collision"])
def test_every_untuned_creature_walks_the_same_on_rough_terrain_on_both_backends(
        model_file, self_collision):
    """Short trials and few networks, to keep the tests quick; long enough for every style
    measure (the stride's lags reach 3 s after the 1 s warm-up)."""
    model, _ = read_model(model_file)
    genes, terrains = population(model, 3, seed=11)
    reference, compiled = both(model, genes, terrains, 5.0,
                               PhysicsParams(self_collision=self_collision), record_fps=30,
                               fall_angle=45.0)
    assert_agree(model, reference, compiled, 5.0)


@needs_numba
@pytest.mark.parametrize("model_file", MODELS + UNTUNED, ids=os.path.basename)
@pytest.mark.parametrize("friction, self_collision", [(0.6, False), (0.2, True)],
                         ids=["mu=0.6", "mu=0.2-self-collision"])
def test_every_creature_slides_the_same_on_ground_of_finite_friction_on_both_backends(
        model_file, friction, self_collision):
    model, _ = read_model(model_file)
    genes, terrains = population(model, 3, seed=13)
    reference, compiled = both(model, genes, terrains, 5.0,
                               PhysicsParams(friction=friction, self_collision=self_collision),
                               record_fps=30, fall_angle=45.0)
    assert_agree(model, reference, compiled, 5.0)


@needs_numba
@pytest.mark.parametrize("model_file", MODELS + UNTUNED, ids=os.path.basename)
def test_trials_that_end_at_the_fall_end_the_same_on_both_backends(model_file):
    """As evolution runs them: the compiled rollout of the fallen stops there. (A creature drawn
    lying flat falls only by turning over, which none of its random networks does in 5 s.)"""
    model, _ = read_model(model_file)
    genes, terrains = population(model, 12, seed=5)
    reference, compiled = both(model, genes, terrains, 5.0, fall_angle=45.0, end_at_fall=True)
    assert reference.fell.any() or not upper_points(model).size
    assert_agree(model, reference, compiled, 5.0)


def assert_agree(model, reference, compiled, seconds):
    """The two rollouts agree: positions and touch (if recorded), falls (whether and when),
    distances, energies, the style measures, the fitness with every style term on, and the
    final state."""
    if reference.frames is not None:
        assert np.all(np.isfinite(reference.frames))
        assert np.max(np.abs(compiled.frames - reference.frames)) <= AGREE_M
        np.testing.assert_array_equal(compiled.touch, reference.touch)
    np.testing.assert_array_equal(compiled.fell, reference.fell)
    np.testing.assert_array_equal(compiled.fell_at, reference.fell_at)
    for field in ("distance", "travel", "energy", "spent"):
        np.testing.assert_allclose(getattr(compiled, field), getattr(reference, field),
                                   rtol=0, atol=AGREE_M, err_msg=field)
    assert set(compiled.style) == set(StyleWatch.MEASURES)
    for name in StyleWatch.MEASURES:
        assert np.all(np.isfinite(reference.style[name])), name
        np.testing.assert_allclose(compiled.style[name], reference.style[name], rtol=0,
                                   atol=AGREE_M, err_msg=name)
    scores = [styled_fitness(*trial_score(model, r, seconds), trial_measures(model, r, seconds),
                             0.001, EVERY_STYLE_TERM, seconds, model.body_length)
              for r in (reference, compiled)]
    np.testing.assert_allclose(scores[1], scores[0], rtol=0, atol=AGREE_M)
    np.testing.assert_allclose(compiled.final.motion, reference.final.motion, rtol=0, atol=AGREE_M)
    np.testing.assert_array_equal(compiled.final.contact, reference.final.contact)
    np.testing.assert_array_equal(compiled.final.contact_line, reference.final.contact_line)


EVERY_STYLE_TERM = StyleParams(target_speed=0.5, upright_weight=1.0, regularity_weight=2.0,
                               smoothness_weight=0.5)


@needs_numba
@pytest.mark.parametrize("model_file, self_collision", [
    (os.path.join(ROOT, "models", "quadruped.txt"), False),
    (os.path.join(ROOT, "tests", "creatures", "giant.txt"), True)], ids=["quadruped", "giant"])
def test_the_compiled_controller_uses_numpys_tanh_so_the_backends_agree_bit_for_bit(
        model_file, self_collision):
    """Where numpy's own tanh loop was found (CPython with a GIL), nothing rounds differently:
    not the trajectories, nor the energy, nor any style measure."""
    from creeper_addon import kernel_numba
    if not kernel_numba.EXACT_TANH:
        pytest.skip("numpy's tanh loop is not reachable here; the backends agree to rounding")
    model, _ = read_model(model_file)
    genes, terrains = population(model, 8, seed=5)
    reference, compiled = both(model, genes, terrains, 10.0,
                               PhysicsParams(self_collision=self_collision), record_fps=60,
                               fall_angle=60.0)
    np.testing.assert_array_equal(compiled.frames, reference.frames)
    np.testing.assert_array_equal(compiled.energy, reference.energy)
    for name in StyleWatch.MEASURES:
        np.testing.assert_array_equal(compiled.style[name], reference.style[name], err_msg=name)


@needs_numba
@pytest.mark.parametrize("self_collision", [False, True], ids=["", "self-collision"])
def test_a_compiled_individual_walks_the_same_whatever_the_batch_it_is_in(self_collision):
    model, _ = read_model(os.path.join(ROOT, "models", "crawler.txt"))
    genes, terrains = population(model, 6, seed=7)
    physics = PhysicsParams(self_collision=self_collision)

    def run(rows):
        return backend.rollout(model, network_for(model, genes[rows]), [terrains[k] for k in rows],
                               4.0, physics, fall_angle=60.0, backend="numba")
    whole = run(list(range(6)))
    for rows in ([0, 1], [2, 3, 4, 5], [5], [3, 1]):
        part = run(rows)
        np.testing.assert_array_equal(part.final.motion, whole.final.motion[:, rows])
        np.testing.assert_array_equal(part.distance, whole.distance[rows])
        np.testing.assert_array_equal(part.energy, whole.energy[rows])


@needs_numba
def test_the_backends_agree_when_muscles_hold_still_and_when_the_body_has_fixed_points():
    from creeper_addon.model import parse_model
    pendulum, _ = parse_model("point 0 3 fixed\npoint 0.4 2.2 1\npoint 0.9 2.0 1\n"
                              "line 0 1\nmuscle 1 2\n")
    for model, controller in ((pendulum, None), (read_model(MODELS[0])[0], None)):
        runs = [backend.rollout(model, controller, [flat_terrain(model)] * 2, 3.0, record_fps=30,
                                fall_angle=60.0, backend=name) for name in ("numpy", "numba")]
        assert np.max(np.abs(runs[0].frames - runs[1].frames)) <= AGREE_M
        np.testing.assert_array_equal(runs[0].fell, runs[1].fell)


def test_auto_is_numba_where_it_runs_else_numpy():
    assert backend.resolve("auto") == ("numba" if backend.numba_available() else "numpy")
    assert backend.resolve("numpy") == "numpy"
    with pytest.raises(backend.BackendError, match="not one of"):
        backend.resolve("cuda")


def test_a_controller_the_kernel_cannot_run_goes_to_numpy_on_auto_and_is_refused_on_numba():
    model, _ = read_model(MODELS[0])

    class Still:
        def forward(self, inputs, time_s):
            return np.zeros((len(inputs), model.n_muscles))
    result = backend.rollout(model, Still(), [flat_terrain()], 0.5, backend="auto")
    assert np.all(np.isfinite(result.final.motion))
    if backend.numba_available():
        with pytest.raises(backend.BackendError, match="network controllers only"):
            backend.rollout(model, Still(), [flat_terrain()], 0.5, backend="numba")


_WITHOUT_NUMBA = """
import importlib.abc, sys
class NoNumba(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "numba" or name.startswith(("numba.", "llvmlite")):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, NoNumba())
"""


def test_the_engine_runs_without_numba_on_numpy_and_says_why_numba_cannot():
    """numba made unimportable: every engine module imports, auto runs on numpy, and asking for
    numba names the problem and the fix."""
    script = _WITHOUT_NUMBA + """
import glob, os, importlib
import numpy as np
os.chdir(sys.argv[1])
sys.path.insert(0, sys.argv[1])
for path in sorted(glob.glob("creeper_addon/*.py")):
    name = os.path.basename(path)[:-3]
    if not name.startswith("kernel_numba") and name != "__main__":
        importlib.import_module("creeper_addon." + name)
assert not any(m.startswith("numba") for m in sys.modules), "an engine module imported numba"
from creeper_addon import backend
from creeper_addon.model import read_model
from creeper_addon.terrain import flat_terrain
model, _ = read_model("models/biped.txt")
assert backend.resolve("auto") == "numpy"
r = backend.rollout(model, None, [flat_terrain()], 1.0, backend="auto")
assert np.isfinite(r.final.motion).all()
try:
    backend.resolve("numba")
except backend.BackendError as e:
    print(e)
"""
    done = subprocess.run([sys.executable, "-c", script, ROOT], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert "numba backend cannot run here" in done.stdout
    assert "pip install numba==" in done.stdout and "--backend numpy" in done.stdout


# --- evolution on each backend ------------------------------------------------------------------

CRAWLER = os.path.join(ROOT, "models", "crawler.txt")


def small(**kw):
    from creeper_addon.settings import EvolveSettings
    return EvolveSettings(**{"population": 7, "generations": 3, "seconds": 1.0, "seed": 5,
                             "hidden": 3, **kw})


@needs_numba
def test_an_evolution_on_numba_is_the_same_for_any_worker_count_and_equals_numpys():
    from creeper_addon import evolve as ev
    crawler = read_model(CRAWLER)[0]
    runs = {}
    for name, workers in (("numba", 1), ("numba", 2), ("numba", 3), ("numpy", 2)):
        run = ev.evolve(ev.Evolution.start(crawler, small(backend=name)), workers=workers)
        runs[name, workers] = run
    checkpoints = [whole_state(r) for k, r in runs.items() if k[0] == "numba"]
    assert checkpoints[0] == checkpoints[1] == checkpoints[2]
    np.testing.assert_allclose(np.array(runs["numpy", 2].history),
                               np.array(runs["numba", 1].history), rtol=0, atol=AGREE_M)


@needs_numba
def test_an_evolution_with_every_style_term_on_scores_and_summarizes_the_same_on_both_backends():
    from creeper_addon import evolve as ev
    strider = read_model(os.path.join(ROOT, "tests", "creatures", "strider.txt"))[0]
    runs = [ev.evolve(ev.Evolution.start(strider, small(
        backend=name, seconds=2.5, generations=2, style=EVERY_STYLE_TERM,
        physics=PhysicsParams(self_collision=True))), workers=1) for name in ("numpy", "numba")]
    np.testing.assert_allclose(np.array(runs[1].history), np.array(runs[0].history), rtol=0,
                               atol=AGREE_M)
    assert runs[1].summaries == runs[0].summaries
    assert all(s["champion"]["jerk"] > 0 and s["champion"]["closure"] > 0
               for s in runs[1].summaries)


@needs_numba
def test_a_resumed_run_on_numba_equals_an_uninterrupted_one(tmp_path):
    from creeper_addon import evolve as ev
    crawler = read_model(CRAWLER)[0]
    whole = ev.evolve(ev.Evolution.start(crawler, small(generations=4, backend="numba")),
                      workers=1)
    ev.evolve(ev.Evolution.start(crawler, small(generations=2, backend="numba")), str(tmp_path),
              workers=1)
    resumed = ev.load_checkpoint(tmp_path / "checkpoint.json", crawler)
    assert resumed.settings.backend == "numba"
    resumed.settings.generations = 4
    ev.evolve(resumed, str(tmp_path), workers=2)
    assert whole_state(resumed) == whole_state(whole)


def whole_state(run) -> dict:
    """Everything a run is between generations: its checkpoint and its whole history."""
    return {**run.checkpoint({}), "fitness": [h.tolist() for h in run.history]}


def small_run(tmp_path):
    """The run folder and the options of a small evolve of the crawler."""
    out = tmp_path / "run"
    return out, [CRAWLER, "--out", out, "--population", 6, "--seconds", 1.0, "--hidden", 3]


def evolve_cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "creeper_addon", "evolve", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300, env=env)


@needs_numba
def test_the_checkpoint_records_the_backend_and_a_resume_on_the_other_one_warns(tmp_path):
    out, common = small_run(tmp_path)
    made = evolve_cli(*common, "--generations", 1, "--backend", "numba")
    assert made.returncode == 0, made.stderr
    checkpoint = json.loads((out / "checkpoint.json").read_text())
    assert checkpoint["settings"]["backend"] == "numba"
    same = evolve_cli(*common, "--generations", 2, "--resume")
    assert same.returncode == 0 and "warning" not in same.stderr
    other = evolve_cli(*common, "--generations", 3, "--resume", "--backend", "numpy")
    assert other.returncode == 0, other.stderr
    assert "evolved on the numba backend and goes on on numpy" in other.stderr
    assert json.loads((out / "checkpoint.json").read_text())["settings"]["backend"] == "numpy"


@needs_numba
def test_a_run_evolved_on_numba_goes_on_with_numpy_where_numba_is_absent(tmp_path):
    out, common = small_run(tmp_path)
    assert evolve_cli(*common, "--generations", 1, "--backend", "numba").returncode == 0
    hidden = tmp_path / "hide"
    hidden.mkdir()
    (hidden / "sitecustomize.py").write_text(_WITHOUT_NUMBA)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(hidden), ROOT])}
    refused = evolve_cli(*common, "--generations", 2, "--resume", "--backend", "numba", env=env)
    assert refused.returncode == 2 and "numba is not installed" in refused.stderr
    went_on = evolve_cli(*common, "--generations", 2, "--resume", env=env)
    assert went_on.returncode == 0, went_on.stderr
    assert "numba cannot run here (numba is not installed)" in went_on.stderr
    assert "goes on on numpy" in went_on.stderr
    assert json.loads((out / "checkpoint.json").read_text())["generation"] == 2


def test_simulate_refuses_an_unknown_backend_and_runs_on_numpy():
    model = os.path.join(ROOT, "models", "biped.txt")
    run = [sys.executable, "-m", "creeper_addon", "simulate", model, "--seconds", "1"]
    bad = subprocess.run([*run, "--backend", "gpu"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "invalid choice: 'gpu'" in bad.stderr
    good = subprocess.run([*run, "--backend", "numpy"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert good.returncode == 0 and "31 frames" in good.stdout


# --- the first compile ----------------------------------------------------------------------------

@needs_numba
def test_one_compiled_kernel_serves_every_kind_of_rollout():
    """With and without a network, frames, a fall rule (ending the trial or not) or
    self-collision: one signature, so the kernel compiles once per machine, not once per kind
    of run."""
    from creeper_addon import kernel_numba
    model, _ = read_model(CRAWLER)
    genes, terrains = population(model, 2, seed=1)
    for controller, fps, fall, end, self_collision in (
            (None, None, None, False, False), (network_for(model, genes), 30, 60.0, False, True),
            (network_for(model, genes), None, None, False, True),
            (network_for(model, genes), None, 60.0, True, False)):
        backend.rollout(model, controller, terrains, 0.2, PhysicsParams(
            self_collision=self_collision), record_fps=fps, fall_angle=fall, end_at_fall=end,
            backend="numba")
    assert len(kernel_numba._run.signatures) == 1


def first_line_of_evolve(tmp_path, cache, *options):
    """The first line a small evolve on numba prints with compile cache `cache` (the process is
    stopped there: a cold compile is not waited for)."""
    return first_line_of(tmp_path, cache, "evolve", "--out", tmp_path / "run", "--population",
                         "4", "--generations", "1", "--seconds", "0.5", *options, stream="stdout")


def first_line_of(tmp_path, cache, command, *options, stream="stderr"):
    """The first line a command on the crawler and numba prints on `stream`, then stopped."""
    process = subprocess.Popen(
        [sys.executable, "-m", "creeper_addon", command, CRAWLER, "--backend", "numba",
         *map(str, options)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env={**os.environ, "NUMBA_CACHE_DIR": str(cache)})
    try:
        return getattr(process, stream).readline().strip()
    finally:
        process.kill()
        process.communicate()


@needs_numba
def test_a_first_compile_is_announced_on_the_console_as_the_first_json_event_and_by_simulate(
        tmp_path):
    empty = tmp_path / "empty-cache"
    assert first_line_of_evolve(tmp_path, empty) == \
        f"compiling the fast kernel (first run only, about {backend.COLD_COMPILE_S} s)"
    assert backend.compiling_message(backend.COLD_COMPILE_S) in first_line_of(
        tmp_path, empty, "simulate", "--seconds", "0.5")
    event = json.loads(first_line_of_evolve(tmp_path, empty, "--json"))
    assert event == {"event": "compiling", "backend": "numba",
                     "about_s": backend.COLD_COMPILE_S}


@needs_numba
def test_a_kernel_in_the_cache_is_loaded_without_a_word(tmp_path):
    backend.warm_up("numba")        # this process's cache holds the kernel now
    line = first_line_of_evolve(tmp_path, os.environ["NUMBA_CACHE_DIR"], "--json")
    assert json.loads(line)["event"] == "start"

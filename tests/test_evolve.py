"""Training mode: determinism across workers, resume (also after kill -9), stopping, the command
line's messages, the output files and the fitness graph."""

import json
import os
import signal
import subprocess
import sys
import time
import zlib

import numpy as np
import pytest

from creeper_addon import evaluation
from creeper_addon import evolve as ev
from creeper_addon import ga
from creeper_addon.settings import DEFAULT_MUTATION, MUSCLE_MAX_DELTA, EvolveSettings, SettingsError
from creeper_addon.genome import load_genome
from creeper_addon.model import parse_model
from creeper_addon import png, runfiles
from creeper_addon.png import BEST, DOT, MEAN, encode_png, render_fitness_graph

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EVOLVE = [sys.executable, "-m", "creeper_addon", "evolve"]

# A four-point inchworm with two muscles: small enough that a generation takes milliseconds.
with open(os.path.join(ROOT, "tests", "worm.txt"), encoding="utf-8") as f:
    WORM = f.read()


@pytest.fixture(scope="module")
def worm():
    return parse_model(WORM, "worm.txt")[0]


def small(**kw):
    return EvolveSettings(**{"population": 6, "generations": 3, "seconds": 1.0, "seed": 5,
                             "hidden": 4, **kw})


def cli(*args, **kw):
    return subprocess.run([*EVOLVE, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=120, **kw)


def read_png(data: bytes) -> np.ndarray:
    """Decode the PNGs encode_png writes (8-bit RGBA, filter 0) by the PNG specification."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, size = 8, b"", None
    while pos < len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        assert zlib.crc32(kind + body) == int.from_bytes(data[pos + 8 + n:pos + 12 + n], "big")
        if kind == b"IHDR":
            size = int.from_bytes(body[:4], "big"), int.from_bytes(body[4:8], "big")
            assert body[8:10] == bytes([8, 6])
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    w, h = size
    rows = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + 4 * w)
    assert np.all(rows[:, 0] == 0)
    return rows[:, 1:].reshape(h, w, 4)


# --- settings --------------------------------------------------------------------------------

def test_settings_round_trip_through_json():
    s = small(energy_weight=0.02, target_fitness=3.5)
    back = EvolveSettings.from_dict(json.loads(json.dumps(s.to_dict())))
    assert back == s
    assert EvolveSettings().population == 50 and EvolveSettings().mu_cross == 0.001
    # The paper's rate is the Paper preset's; the default mutates 3.5 times as often (settings.py).
    assert EvolveSettings().mu_mut == DEFAULT_MUTATION == 0.35 and ga.MU_MUT == 0.1
    assert EvolveSettings().elites == 3
    assert EvolveSettings().control.max_delta == MUSCLE_MAX_DELTA == 0.1


@pytest.mark.parametrize("change, message", [
    ({"population": 0}, "population must be a whole number >= 1"),
    ({"elites": 9}, "elites \\(9\\) cannot exceed the population \\(6\\)"),
    ({"mu_mut": 1.5}, "mu_mut must be a number from 0 to 1"),
    ({"seconds": -1.0}, "seconds must be a number"),
    ({"hidden": 2.5}, "hidden must be a whole number"),
])
def test_bad_settings_are_named(change, message):
    with pytest.raises(SettingsError, match=message):
        small(**change).check()


def test_terrain_seeds_depend_on_seed_generation_and_index_only():
    seeds = {evaluation.terrain_seed(s, g, i) for s in (0, 1) for g in (0, 1) for i in (0, 1)}
    assert len(seeds) == 8


def test_every_individual_of_every_generation_walks_its_own_ground(worm):
    """The same network scores differently on each individual's ground and in each generation
    (paper §5.2), and the same again when asked again."""
    import dataclasses
    from creeper_addon.controller import genome_length, random_genes
    genes = np.tile(random_genes(np.random.default_rng(1), 1, genome_length(8, 4, 2)), (3, 1))
    # Drawn past the level start of random ground, so that a one-second trial meets bumps.
    ahead = dataclasses.replace(worm, points=worm.points + [5.0, 0.0])
    evaluator = evaluation.Evaluator(ahead, small(), 1)
    first, second = evaluator.evaluate(genes, 1)[0], evaluator.evaluate(genes, 2)[0]
    assert len(set(first.tolist())) == 3 and not np.array_equal(first, second)
    assert np.array_equal(evaluator.evaluate(genes, 1)[0], first)


def test_fitness_is_distance_less_weighted_energy_spent_on_changing_outputs(worm):
    """Eq. 14: the energy is Σ over control steps and muscles of |Δ output|, here counted from a
    record of what the real network said."""
    from creeper_addon.controller import genome_length, network_for, random_genes
    from creeper_addon.simulate import rollout
    from creeper_addon.terrain import flat_terrain
    genes = random_genes(np.random.default_rng(2), 2, genome_length(8, 4, 2))
    net, said = network_for(worm, genes, 4), []

    class Recording:
        def forward(self, inputs, time_s):
            said.append(net.forward(inputs, time_s))
            return said[-1]

    result = rollout(worm, Recording(), [flat_terrain()] * 2, 2.0)
    expected = np.abs(np.diff(np.array(said), axis=0)).sum(axis=(0, 2))
    assert (expected > 0).all() and result.energy == pytest.approx(expected, rel=1e-12)
    evaluator = evaluation.Evaluator(worm, small(energy_weight=0.5), 1)
    fitness, distance, energy = evaluator.evaluate(genes, 0)
    assert (energy > 0).all() and np.array_equal(fitness, distance - 0.5 * energy)


# --- determinism -----------------------------------------------------------------------------

def whole_state(run) -> dict:
    """The run's checkpoint with its history in it."""
    return run.checkpoint([h.tolist() for h in run.history])


def test_one_worker_and_several_give_bit_identical_runs(worm):
    runs = []
    for workers in (1, 2, 4):
        run = ev.evolve(ev.Evolution.start(worm, small(population=7)), workers=workers)
        runs.append(whole_state(run))
    assert runs[0] == runs[1] == runs[2]
    history = runs[0]["history"]
    assert len(history) == 3 and len(set(history[0])) == 7


def test_resumed_run_equals_uninterrupted_run(worm, tmp_path):
    whole = whole_state(ev.evolve(ev.Evolution.start(worm, small(generations=4)), workers=1))
    part = ev.Evolution.start(worm, small(generations=2))
    ev.evolve(part, str(tmp_path), workers=1)
    resumed = ev.load_checkpoint(tmp_path / "checkpoint.json", worm)
    assert resumed.generation == 2
    resumed.settings.generations = 4
    ev.evolve(resumed, str(tmp_path), workers=2)
    assert whole_state(resumed) == whole


def test_evolution_selects_better_walkers_than_chance(worm):
    run = ev.evolve(ev.Evolution.start(worm, small(population=16, generations=6, seconds=2.0)),
                    workers=1)
    first, last = run.history[0], run.history[-1]
    # The elites (best 3 of the previous generation) are re-tested on new ground: the mean of
    # a selected population beats the random one it came from.
    assert np.mean(last) > np.mean(first)


def test_a_numerical_blow_up_scores_nothing(worm):
    from creeper_addon.controller import genome_length, network_for, random_genes
    from creeper_addon.simulate import rollout, stayed_physical, trial_score
    from creeper_addon.terrain import flat_terrain
    genes = random_genes(np.random.default_rng(0), 3, genome_length(8, 4, 2))
    result = rollout(worm, network_for(worm, genes, 4), [flat_terrain()] * 3, 1.0)
    assert stayed_physical(worm, result, 1.0).tolist() == [True] * 3
    result.final.x[1] *= 1e6                  # torn apart: lines 10^6 times their length
    result.distance[2] = 11.0                 # 11 m in 1 s: flung, not walked
    assert stayed_physical(worm, result, 1.0).tolist() == [True, False, False]
    distance, energy = trial_score(worm, result, 1.0)
    assert distance.tolist() == [result.distance[0], 0.0, 0.0]
    assert energy.tolist() == [result.energy[0], 0.0, 0.0] and result.energy[0] > 0


def test_target_fitness_stops_early(worm):
    run = ev.evolve(ev.Evolution.start(worm, small(generations=50, target_fitness=-1e9)), workers=1)
    assert run.generation == 1


# --- output files ----------------------------------------------------------------------------

def test_best_ever_keeps_the_highest_champion_beside_the_latest(worm, tmp_path):
    """The latest champion can score less than an earlier one (elites meet new terrain every
    generation); best-ever.json keeps the earlier one, and so does a checkpoint."""
    run = ev.Evolution.start(worm, small(generations=3))
    first = run.genes.copy()
    run.advance(np.array([0.1, 0.5, 0.2, 0.0, 0.3, 0.4]))
    run.advance(np.array([0.2, 0.1, 0.3, 0.25, 0.0, 0.1]))
    runfiles.RunFiles(str(tmp_path)).begin(run)
    best_ever = load_genome(tmp_path / "best-ever.json", worm)
    assert (best_ever.fitness, best_ever.generation) == (0.5, 1)
    assert np.array_equal(best_ever.genes, first[1])
    assert best_ever.terrain_seed == evaluation.terrain_seed(run.settings.seed, 0, 1)
    latest = load_genome(tmp_path / "best.json", worm)
    assert (latest.fitness, latest.generation) == (0.3, 2)
    resumed = ev.load_checkpoint(tmp_path / "checkpoint.json", worm)
    assert resumed.best_ever_genome().to_dict() == best_ever.to_dict()
    resumed.advance(np.array([0.5, 0.5, 0.6, 0.5, 0.5, 0.5]))    # a new best ever
    assert resumed.best_ever_genome().generation == resumed.best_genome().generation == 3
    resumed.advance(np.full(6, 0.6))                              # equal is not better
    assert resumed.best_ever_genome().generation == 3


def test_output_files_describe_the_run(worm, tmp_path):
    events, folder_at_start = [], []

    def report(event):
        if event["event"] == "start":
            folder_at_start.append(json.loads((tmp_path / "checkpoint.json").read_text()))
        else:
            events.append(event)

    run = ev.evolve(ev.Evolution.start(worm, small()), str(tmp_path), workers=1, report=report)
    # A reader told of the start (the add-on) finds the run as it starts in its folder.
    assert [(c["generation"], c["settings"]["generations"]) for c in folder_at_start] == [(0, 3)]
    assert [e["generation"] for e in events] == [1, 2, 3]
    history = json.loads((tmp_path / "history.json").read_text())
    assert history["fitness"] == [e["fitness"] for e in events]
    assert history["best"] == [max(e["fitness"]) for e in events]
    best = load_genome(tmp_path / "best.json", worm)
    # Numbered as the console and the events number it: the champion of generation 3 of 3.
    assert best.fitness == max(events[-1]["fitness"]) and best.generation == 3
    assert best.hidden == 4 and best.settings["seconds"] == 1.0
    # What a replay (simulate --genome, Bake) reads back from it: the run's own settings.
    assert best.physics == run.settings.physics and best.control == run.settings.control
    assert best.terrain_params == run.settings.terrain
    assert best.energy_weight == run.settings.energy_weight
    # The champion replays: the same genome on the same terrain walks the same distance.
    f, _, _ = evaluation.Evaluator(worm, run.settings, 1).evaluate(np.tile(best.genes, (6, 1)), 2)
    assert f[int(np.argmax(events[-1]["fitness"]))] == best.fitness
    assert best.terrain_seed == evaluation.terrain_seed(run.settings.seed, 2,
                                                        int(np.argmax(events[-1]["fitness"])))
    img = read_png((tmp_path / "fitness.png").read_bytes())
    assert img.shape == (400, 640, 4)
    ckpt = json.loads((tmp_path / "checkpoint.json").read_text())
    assert ckpt["generation"] == 3 and len(ckpt["population"]) == 6
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".tmp")]


def test_fitness_graph_draws_dots_best_and_mean():
    rng = np.random.default_rng(0)
    history = [rng.normal(g * 0.1, 1.0, 30) for g in range(40)]
    img = render_fitness_graph(history, 320, 200)
    assert img.shape == (200, 320, 4) and img.dtype == np.uint8
    colours = {tuple(c) for c in img.reshape(-1, 4)}
    assert {DOT, BEST, MEAN} <= colours
    # Right of the legend, the best line runs above the mean line in every column.
    for x in range(160, 300, 10):
        b = np.flatnonzero(np.all(img[:, x] == BEST, axis=1))
        m = np.flatnonzero(np.all(img[:, x] == MEAN, axis=1))
        assert len(b) and len(m) and b.mean() < m.mean()
    assert np.array_equal(read_png(encode_png(img)), img)
    # One catastrophic individual (a blow-up, NaN) does not squash the graph.
    spoiled = [h.copy() for h in history]
    spoiled[10][3], spoiled[20][0] = -8e122, np.nan
    img2 = render_fitness_graph(spoiled, 320, 200)
    for x in range(160, 300, 10):
        b1 = np.flatnonzero(np.all(img[:, x] == BEST, axis=1))
        b2 = np.flatnonzero(np.all(img2[:, x] == BEST, axis=1))
        assert abs(b1.mean() - b2.mean()) <= 3
    empty = render_fitness_graph([], 100, 80)
    assert empty.shape == (80, 100, 4)


def test_fitness_graph_numbers_generations_from_1_as_the_console_does():
    """The x axis of 5 generations runs from 1 (the first) to 5 (generation 5/5)."""
    img = render_fitness_graph([np.linspace(-1, g + 1, 7) for g in range(5)], 320, 200)
    left, right, bottom = 56, 320 - 12, 200 - 34

    def tick_label(x, text):
        canvas = png._Canvas(320, 200)
        canvas.text(x, bottom + 8, text, png.AXIS, align="center")
        return canvas.img

    for x, text in ((left, "1"), (right, "5")):
        region = np.s_[bottom + 8:bottom + 24, x - 8:x + 8]
        drawn = np.all(img[region] == png.AXIS, axis=-1)
        assert np.array_equal(drawn, np.all(tick_label(x, text)[region] == png.AXIS, axis=-1))
    # The first generation's dots stand on the axis' left end.
    dots = np.flatnonzero(np.all(img == DOT, axis=-1).any(axis=0))
    assert abs(dots.min() - left) <= 1 and abs(dots.max() - right) <= 1


# --- the command line ------------------------------------------------------------------------

def test_json_lines_and_exit_code(worm_file, tmp_path):
    out = tmp_path / "run"
    p = cli(worm_file, "--out", out, "--population", 5, "--generations", 2, "--seconds", 0.5,
            "--hidden", 3, "--json", "--workers", 1)
    assert p.returncode == 0, p.stderr
    lines = [json.loads(line) for line in p.stdout.splitlines()]
    assert [e["event"] for e in lines] == ["start", "generation", "generation", "done"]
    assert lines[0]["generations"] == 2 and lines[0]["population"] == 5
    assert lines[2]["generation"] == 2 and len(lines[2]["fitness"]) == 5
    assert lines[-1]["best"] == max(lines[2]["fitness"])
    # A finished run resumed with more generations continues where it stopped.
    p = cli(worm_file, "--out", out, "--generations", 3, "--resume", "--json")
    assert p.returncode == 0, p.stderr
    lines = [json.loads(line) for line in p.stdout.splitlines()]
    assert [e.get("generation") for e in lines] == [2, 3, 3]


def test_physics_options_reach_the_evolution_and_bind_its_resume(worm_file, worm, tmp_path):
    """--gravity, --drag, --self-collision and --friction make the run the API makes with those
    physics, and a resume cannot change them."""
    from creeper_addon.physics import PhysicsParams
    out = tmp_path / "moon"
    p = cli(worm_file, "--out", out, "--population", 6, "--generations", 2, "--seconds", 1,
            "--seed", 5, "--hidden", 4, "--gravity", 1.62, "--drag", 0, "--self-collision",
            "--friction", 0.5, "--workers", 1)
    assert p.returncode == 0, p.stderr
    moon = PhysicsParams(gravity=1.62, drag=0.0, self_collision=True, friction=0.5)
    expected = ev.evolve(ev.Evolution.start(worm, small(generations=2, physics=moon)), workers=1)
    history = json.loads((out / "history.json").read_text())["fitness"]
    assert history == [h.tolist() for h in expected.history]
    earth = ev.evolve(ev.Evolution.start(worm, small(generations=2)), workers=1)
    assert history != [h.tolist() for h in earth.history]
    assert load_genome(out / "best.json").physics == moon

    for flag, message in ((["--gravity", 9.81], "physics gravity 1.62; cannot resume with 9.81"),
                          (["--no-self-collision"], "physics self_collision True; cannot resume "
                                                    "with False"),
                          (["--friction", "inf"], "physics friction 0.5; cannot resume with inf")):
        one_line_error(cli(worm_file, "--out", out, "--generations", 3, "--resume", *flag),
                       message)
    p = cli(worm_file, "--out", out, "--generations", 3, "--resume", "--gravity", 1.62,
            "--self-collision", "--friction", 0.5)
    assert p.returncode == 0, p.stderr


def test_an_overwritten_run_keeps_nothing_of_the_old_one(worm_file, tmp_path):
    out = tmp_path / "run"
    assert cli(worm_file, "--out", out, "--population", 4, "--generations", 1, "--seconds", 0.5,
               "--hidden", 3, "--workers", 1).returncode == 0
    assert (out / "best.json").exists()
    p = cli(worm_file, "--out", out, "--population", 4, "--generations", 0, "--overwrite")
    assert p.returncode == 0 and "done after 0 generations: nothing evolved yet" in p.stdout
    assert "Traceback" not in p.stderr
    assert not (out / "best.json").exists(), "the old run's champion is not this run's"
    assert json.loads((out / "history.json").read_text())["fitness"] == []


def test_kill_9_mid_run_then_resume_equals_uninterrupted(worm_file, tmp_path):
    # Generations enough that the kill at generation 2 lands mid-run even after a stall.
    args = ["--population", 6, "--generations", 30, "--seconds", 1.0, "--hidden", 3,
            "--seed", 9, "--json"]
    whole = tmp_path / "whole"
    assert cli(worm_file, "--out", whole, *args).returncode == 0
    broken = tmp_path / "broken"
    proc = subprocess.Popen([*EVOLVE, worm_file, "--out", str(broken), *map(str, args)],
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if json.loads(line).get("generation") == 2 and json.loads(line)["event"] == "generation":
            break
    proc.kill()
    proc.wait()
    assert json.loads((broken / "checkpoint.json").read_text())["generation"] < 30
    # What a kill in the middle of a write leaves: a temporary of one of the run's files.
    (broken / ".tmp-0123456789ab-history.json").write_text('{"format": "creeper-hist')
    (broken / ".tmp-0123456789ab-notes.txt").write_text("the user's")
    p = cli(worm_file, "--out", broken, "--resume", "--json")
    assert p.returncode == 0, p.stderr
    assert (json.loads((broken / "checkpoint.json").read_text())
            == json.loads((whole / "checkpoint.json").read_text()))
    assert (broken / "history.json").read_text() == (whole / "history.json").read_text()
    assert (broken / "best.json").read_text() == (whole / "best.json").read_text()
    assert sorted(f.name for f in broken.iterdir()) == [".tmp-0123456789ab-notes.txt",
                                                         *sorted([*ev.OUTPUTS, "run.lock"])]


@pytest.mark.parametrize("how", ["SIGINT", "SIGTERM", "stdin", "SIGTERM+SIGINT"])
def test_stop_exits_130_with_a_resumable_checkpoint(worm_file, tmp_path, how):
    out = tmp_path / "run"
    args = [worm_file, "--out", out, "--population", 6, "--generations", 1000, "--seconds", 1.0,
            "--hidden", 3, "--json", "--watch-stdin"]
    proc = subprocess.Popen([*EVOLVE, *map(str, args)], cwd=ROOT, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:
            if json.loads(line)["event"] == "generation":
                break
        if how == "stdin":
            proc.stdin.close()
            proc.stdin = None
        else:
            for name in how.split("+"):
                proc.send_signal(getattr(signal, name))
        rest, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    stopped = json.loads(rest.splitlines()[-1])
    assert stopped["event"] == "stopped" and "Traceback" not in err
    ckpt = json.loads((out / "checkpoint.json").read_text())
    assert ckpt["generation"] == stopped["generation"] >= 1
    p = cli(worm_file, "--out", out, "--resume", "--generations", stopped["generation"] + 1,
            "--json")
    assert p.returncode == 0, p.stderr


def _state_and_parent(pid):
    """(state letter, parent pid) of a process from Linux's /proc, None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            state, parent = f.read().rsplit(")", 1)[1].split()[:2]
    except (OSError, IndexError, ValueError):
        return None
    return state, int(parent)


def alive(pid):
    found = _state_and_parent(pid)
    return found is not None and found[0] != "Z"


def children(pid):
    """Pids of the live processes whose parent is `pid`."""
    stats = {int(entry): _state_and_parent(entry) for entry in os.listdir("/proc")
             if entry.isdigit()}
    return [child for child, stat in stats.items()
            if stat is not None and stat[0] != "Z" and stat[1] == pid]


def launch(worm_file, out, seconds=1.0):
    """An endless two-worker run in its own process group."""
    args = [worm_file, "--out", out, "--population", 6, "--generations", 1000, "--seconds",
            seconds, "--hidden", 3, "--json", "--workers", 2]
    return subprocess.Popen([*EVOLVE, *map(str, args)], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def start_run(worm_file, out):
    """launch's run, once its first generation is in."""
    proc = launch(worm_file, out)
    for line in proc.stdout:
        if json.loads(line)["event"] == "generation":
            return proc
    raise AssertionError(proc.stderr.read())


def end_group(proc):
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_stop_sent_to_the_whole_process_group_stops_the_run(worm_file, tmp_path):
    """timeout, systemd and farm schedulers signal the whole group, so workers die at any
    moment, also while one waits for work: that used to hang the run for ever."""
    for k in range(6):
        proc = start_run(worm_file, tmp_path / f"run{k}")
        try:
            time.sleep(0.013 * k)
            os.killpg(proc.pid, signal.SIGTERM)
            _, err = proc.communicate(timeout=20)
        finally:
            end_group(proc)
        assert proc.returncode == 130 and "Traceback" not in err, err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_stop_that_reaches_the_workers_first_stops_the_run(worm_file, tmp_path):
    """A tree kill signals the children before the parent: the workers leave stops to it, so
    the run stops (130) however long the parent's signal takes, rather than fail."""
    proc = start_run(worm_file, tmp_path / "run")
    try:
        workers = children(proc.pid)
        for pid in workers:
            os.kill(pid, signal.SIGTERM)
        time.sleep(0.5)
        assert all(alive(pid) for pid in workers)
        proc.terminate()
        _, err = proc.communicate(timeout=20)
    finally:
        end_group(proc)
    assert proc.returncode == 130 and "Traceback" not in err, err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_worker_that_dies_is_reported_and_the_run_resumes(worm_file, tmp_path):
    """Killed alone (the OOM killer, say): the run did not stop, it failed."""
    proc = start_run(worm_file, tmp_path / "run")
    try:
        os.kill(children(proc.pid)[0], signal.SIGKILL)
        rest, err = proc.communicate(timeout=20)
    finally:
        end_group(proc)
    assert proc.returncode == 1
    assert err.strip() == ("error: an evaluation worker died (exit code -9); the run can "
                           "resume from its checkpoint")
    assert json.loads(rest.splitlines()[-1])["event"] == "error"
    generation = json.loads((tmp_path / "run" / "checkpoint.json").read_text())["generation"]
    p = cli(worm_file, "--out", tmp_path / "run", "--resume", "--generations", generation + 1)
    assert p.returncode == 0, p.stderr


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_AS is Linux's")
def test_an_evaluation_out_of_memory_in_the_main_process_is_reported_in_one_line(tmp_path):
    """With one worker (a one-core node's default) the main process evaluates: a MemoryError
    is reported as a worker's is, not as a traceback. 5000 terrains of 1764 points need an array
    of 673 MB, beyond the 600 MB the process may map."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (600_000_000, 600_000_000))

    p = cli(os.path.join(ROOT, "models", "biped.txt"), "--out", tmp_path / "run",
            "--population", 5000, "--generations", 1, "--seconds", 0.01, "--workers", 1,
            "--json", preexec_fn=limit, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert p.returncode == 1
    assert p.stderr.startswith("error: an evaluation failed: MemoryError: ")
    assert len(p.stderr.strip().splitlines()) == 1
    event = json.loads(p.stdout.splitlines()[-1])
    assert event["event"] == "error" and event["message"] == p.stderr[len("error: "):].strip()


def test_killing_the_run_ends_its_workers(worm_file, tmp_path):
    """kill -9 leaves the workers no parent to answer: they end at once, quietly, not after
    the chunk they are evaluating (here 3 trials of 600 s: several seconds)."""
    proc = launch(worm_file, tmp_path / "run", seconds=600)
    try:
        deadline = time.monotonic() + 20
        while len(children(proc.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        workers = children(proc.pid)
        assert len(workers) == 2
        time.sleep(0.3)                     # into the first generation's chunks
        proc.kill()
        proc.wait()
        deadline = time.monotonic() + 2
        while any(alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(alive(w) for w in workers)
        assert "Traceback" not in proc.stderr.read()
    finally:
        end_group(proc)


def one_line_error(p, *fragments):
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1, p.stderr
    for fragment in fragments:
        assert fragment in p.stderr, p.stderr


def test_bad_input_gives_one_line_and_exit_2(worm_file, tmp_path):
    one_line_error(cli(tmp_path / "nope.txt", "--out", tmp_path / "o"), "nope.txt",
                   "cannot read model")
    one_line_error(cli(worm_file, "--out", tmp_path / "o", "--population", 0),
                   "population must be")
    one_line_error(cli(worm_file, "--out", tmp_path / "o", "--resume"), "nothing to resume")
    one_line_error(cli(worm_file, "--out", tmp_path / "o", "--roughness", 3), "roughness")
    one_line_error(cli(worm_file, "--out", tmp_path / "o", "--gravity", "inf"),
                   "gravity must be a number, not inf")
    p = cli(worm_file, "--out", tmp_path / "o", "--elites", 60, "--json")
    assert json.loads(p.stdout.splitlines()[-1])["event"] == "error"
    one_line_error(p, "elites (60) cannot exceed the population (50)")


def test_generations_count_the_runs_total_and_a_resume_behind_it_is_refused(worm_file, tmp_path):
    out = tmp_path / "run"
    p = cli(worm_file, "--out", out, "--population", 4, "--generations", 3, "--seconds", 0.5,
            "--hidden", 3, "--workers", 1)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[0] == (f"evolving worm: population 4, generations 1 to 3, "
                                        f"into {out}, on this process")
    assert p.stdout.splitlines()[-2].startswith("generation 3/3 ")
    before = {name: (out / name).read_bytes() for name in os.listdir(out)}
    one_line_error(cli(worm_file, "--out", out, "--resume", "--generations", 2),
                   "the run has 3 generations done, more than the 2 asked for: generations "
                   "count the run's total, so ask for more than 3 to go on")
    assert {name: (out / name).read_bytes() for name in os.listdir(out)} == before
    p = cli(worm_file, "--out", out, "--resume", "--generations", 4)
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[0].startswith("evolving worm: population 4, generation 4 "
                                               "(3 done)")
    assert p.stdout.splitlines()[1].startswith("generation 4/4 ")


def test_bad_checkpoints_are_refused_clearly(worm_file, tmp_path):
    out = tmp_path / "run"
    assert cli(worm_file, "--out", out, "--population", 4, "--generations", 1, "--seconds", 0.5,
               "--hidden", 3).returncode == 0
    one_line_error(cli(worm_file, "--out", out, "--generations", 2), "already holds a run",
                   "--resume")
    one_line_error(cli(worm_file, "--out", out, "--resume", "--seed", 7),
                   "was made with seed 0", "cannot resume with 7")
    ckpt = out / "checkpoint.json"
    good = ckpt.read_text()
    other = tmp_path / "other.txt"
    other.write_text(WORM.replace("name worm", "name slug") + "point 0.3 -0.2\nmuscle 4 1\n")
    one_line_error(cli(other, "--out", out, "--resume"),
                   "evolved for model 'worm' (4 points, 6 lines, 2 muscles), not for 'slug'")
    moved = tmp_path / "moved.txt"
    moved.write_text(WORM.replace("point 0 0", "point 0.01 0", 1))
    assert moved.read_text() != WORM
    one_line_error(cli(moved, "--out", out, "--resume"),
                   "not for 'worm' (4 points, 6 lines, 2 muscles), which differs in its name, "
                   "shape or settings")
    ckpt.write_text(good[: len(good) // 3])
    one_line_error(cli(worm_file, "--out", out, "--resume"), "checkpoint.json:1",
                   "not a valid checkpoint file")
    ckpt.write_text(json.dumps({"format": "creeper-genome"}))
    one_line_error(cli(worm_file, "--out", out, "--resume"), "not a Creeper checkpoint")
    d = json.loads(good)
    d["population"][1][0] = 1 << 20
    ckpt.write_text(json.dumps(d))
    one_line_error(cli(worm_file, "--out", out, "--resume"), "genome 1", "gene 0 is 1048576")
    for edit, message in ((lambda d: d["best"].update(fitness="nan"), "needs a finite fitness"),
                          (lambda d: d["best"].update(fitness=10 ** 400), "needs a finite fitness"),
                          (lambda d: d["population"][2].__setitem__(3, True),
                           "genome 2: gene 3 is True"),
                          (lambda d: d["settings"]["physics"].update(gravity=10 ** 400),
                           "gravity must be a number"),
                          (lambda d: d["settings"].update(seconds=10 ** 400),
                           "seconds must be a number"),
                          (lambda d: d["rng"].update(uinteger=-1), "bad random generator state")):
        d = json.loads(good)
        edit(d)
        ckpt.write_text(json.dumps(d))
        one_line_error(cli(worm_file, "--out", out, "--resume"), message)
    ckpt.write_text(good)
    lines = out / "history.jsonl"
    good_lines = lines.read_bytes()
    for k, bad in ((2, float("inf")), (1, 10 ** 400), (3, True)):
        header, row = good_lines.splitlines(keepends=True)
        row = json.loads(row)
        row["fitness"][k] = bad
        lines.write_bytes(header + (json.dumps(row) + "\n").encode())
        d = json.loads(good)
        d["history"]["bytes"] = lines.stat().st_size
        ckpt.write_text(json.dumps(d))
        one_line_error(cli(worm_file, "--out", out, "--resume"),
                       "history of generation 0 must list 4 finite numbers")
    lines.write_bytes(good_lines)
    ckpt.write_text(good)
    assert cli(worm_file, "--out", out, "--resume", "--generations", 2).returncode == 0


def test_gait_bench_reports_distance_in_body_lengths(worm_file, capsys):
    from creeper_addon import gaitbench
    assert gaitbench.main(["--models", worm_file, "--seeds", "2", "--generations", "2",
                           "--population", "4", "--seconds", "0.5", "--workers", "1",
                           "--no-timing", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    runs = result["runs"]
    assert [(r["model"], r["seed"]) for r in runs] == [("worm", 1), ("worm", 2)]
    for r in runs:
        assert r["body_lengths"] == pytest.approx(r["distance"] / 0.6)
        assert r["distance_min"] <= r["distance"]
    assert result["timing"] is None
    assert gaitbench.main(["--models", worm_file, "--population", "0"]) == 2


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers")
def test_gait_bench_reports_a_dead_worker_in_one_line(worm_file, monkeypatch, capsys):
    from creeper_addon import gaitbench
    monkeypatch.setattr(evaluation._Task, "evaluate", lambda *args: os._exit(3))
    assert gaitbench.main(["--models", worm_file, "--seeds", "1", "--generations", "1",
                           "--population", "4", "--seconds", "0.5", "--workers", "2",
                           "--no-timing"]) == 1
    assert capsys.readouterr().err == "error: an evaluation worker died (exit code 3)\n"


def test_gait_bench_refuses_what_it_cannot_run_or_would_overwrite(worm_file, tmp_path, capsys):
    from creeper_addon import gaitbench
    quick = ["--models", worm_file, "--seeds", "1", "--generations", "1", "--population", "4",
             "--seconds", "0.5", "--workers", "1", "--no-timing"]
    out = tmp_path / "runs"
    assert gaitbench.main([*quick, "--out", str(out)]) == 0
    checkpoint = (out / "worm-seed1" / "checkpoint.json").read_bytes()
    capsys.readouterr()
    stiff = tmp_path / "stiff.txt"
    stiff.write_text("name stiff\npoint 0 0\npoint 1 0\nline 0 1\n")
    for extra, message in (([], "worm-seed1 already holds a run"),
                           (["--generations", "0"], "must be at least 1"),
                           (["--models", str(stiff)], "'stiff' has no muscles")):
        assert gaitbench.main([*quick, "--out", str(out), *extra]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
    assert (out / "worm-seed1" / "checkpoint.json").read_bytes() == checkpoint
    (tmp_path / "file").write_text("")
    assert gaitbench.main([*quick, "--out", str(tmp_path / "file")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


@pytest.fixture
def stop_signal():
    """evolve's stop handlers in this process, as the command installs them, for one test."""
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    ev.StopSignal().install()
    yield
    for sig, handler in handlers.items():
        signal.signal(sig, handler)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks")
def test_a_stop_while_workers_start_leaves_them_to_the_parent(worm, monkeypatch, capfd,
                                                             stop_signal):
    """A forked worker has the parent's stop handler until _worker_init replaces it; a stop to
    the process group in that window must leave it to the parent, as any stop, not make it
    raise the parent's Stopped and print a traceback. The window is widened to half a second."""
    started = evaluation._worker_init

    def slow_init(*args):
        time.sleep(0.5)
        return started(*args)

    monkeypatch.setattr(evaluation, "_worker_init", slow_init)
    evaluator = evaluation.Evaluator(worm, small(), workers=2)
    workers = list(evaluator.pool.processes)
    try:
        for worker in workers:
            os.kill(worker.pid, signal.SIGTERM)
        time.sleep(1.0)
        assert [worker.exitcode for worker in workers] == [None, None]
    finally:
        evaluator.close()
    assert "Traceback" not in capfd.readouterr().err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks; reads /proc")
def test_a_stop_that_arrives_while_workers_start_ends_those_started(worm, monkeypatch,
                                                                  stop_signal):
    """A stop sent while workers are forked must end those already started. Another thread is
    running, as --watch-stdin's is, so the signal may reach it, and Python then runs the main
    thread's handler at any moment, also between a fork and its bookkeeping."""
    import multiprocessing.context
    import threading
    start, forked = multiprocessing.context.ForkProcess.start, []

    def start_then_stop(process):
        start(process)
        forked.append(process.pid)
        signal.pthread_kill(thread.ident, signal.SIGTERM)   # it has the signal unblocked
        time.sleep(0.05)        # Python runs the handler here, in the main thread, right after

    monkeypatch.setattr(multiprocessing.context.ForkProcess, "start", start_then_stop)
    bystander = threading.Event()
    thread = threading.Thread(target=bystander.wait, daemon=True)
    thread.start()
    try:
        with pytest.raises(ev.Stopped) as caught:     # kept: its frames must not keep workers
            evaluation.Evaluator(worm, small(), workers=2)
        assert forked and not any(alive(pid) for pid in forked)
        assert caught.value is not None
    finally:
        bystander.set()

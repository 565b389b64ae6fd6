"""Fitness with style (issue 17): each term moves the score the way its name says, on hand-made
trajectories and on real rollouts; with every term off the fitness is eq. 14's bit for bit; a
resume keeps the terms; and every generation says what share fell, broke the physics or went
backwards, and why, when no one scored, in the events, history.json and on stderr."""

import json
import math
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from creeper_addon import evaluation
from creeper_addon import evolve as ev
from creeper_addon.controller import genome_length, n_inputs, n_outputs, random_genes
from creeper_addon.model import parse_model
from creeper_addon.physics import Body
from creeper_addon.settings import EvolveSettings, SettingsError
from creeper_addon.simulate import fitness, rollout, trial_score
from creeper_addon.style import (STANDARD_GRAVITY, StyleParams, StyleWatch, styled_fitness)
from creeper_addon.terrain import flat_terrain
from tests.test_evolve import WORM

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EVOLVE = [sys.executable, "-m", "creeper_addon", "evolve"]

def model_of(text):
    return parse_model(text, "model.txt")[0]


@pytest.fixture(scope="module")
def worm():
    return model_of(WORM)


def small(**kw):
    return EvolveSettings(**{"population": 6, "generations": 3, "seconds": 1.0, "seed": 5,
                             "hidden": 4, **kw})


def cli(*args):
    return subprocess.run([*EVOLVE, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def watch_moves(model, poses, centre_path=None, hz=10.0):
    """StyleWatch's measures of one body whose points follow `poses` (T, P, 2), sampled at
    `hz`, shifted along `centre_path` (T, 2) if given."""
    watch = StyleWatch(Body(model), 1, hz, len(poses) / hz)
    for k, pose in enumerate(poses):
        at = pose + (0 if centre_path is None else centre_path[k])
        watch.look(SimpleNamespace(x=at[None, :, 0], y=at[None, :, 1]), k / hz)
    return {name: float(v[0]) for name, v in watch.result(1).items()}


def rotated(points, angle):
    c, s = math.cos(angle), math.sin(angle)
    centre = points.mean(axis=0)
    return (points - centre) @ np.array([[c, s], [-s, c]]) + centre


# --- each term, on hand-made numbers and trajectories ----------------------------------------

def test_target_speed_peaks_at_the_target_and_is_eq_14_below_it():
    seconds, length = 10.0, 2.0
    style = StyleParams(target_speed=0.25, speed_unit="bodies")       # 0.5 m/s: 5 m in 10 s
    distance = np.linspace(-1.0, 10.0, 111)
    energy = np.full_like(distance, 3.0)
    score = styled_fitness(distance, energy, {}, 0.01, style, seconds, length)
    assert distance[np.argmax(score)] == pytest.approx(5.0)
    below = distance <= 5.0
    assert np.allclose(score[below], fitness(distance, energy, 0.01)[below])
    # Past the target, each metre too far costs as much as a metre short.
    assert score[distance == pytest.approx(7.0)] == pytest.approx(score[distance ==
                                                                        pytest.approx(3.0)])
    metres = styled_fitness(distance, energy, {}, 0.01, StyleParams(target_speed=0.5), seconds,
                            length)
    assert np.array_equal(metres, score)


def test_upright_measures_the_turn_from_the_drawn_pose_and_penalises_it(worm):
    drawn = worm.points
    leaning = watch_moves(worm, [rotated(drawn, math.radians(30))] * 20)
    upright = watch_moves(worm, [drawn] * 20)
    assert math.degrees(leaning["tilt"]) == pytest.approx(30, abs=1e-6)
    assert upright["tilt"] == pytest.approx(0, abs=1e-9)
    style = StyleParams(upright_weight=0.5)
    scores = [styled_fitness(np.array([2.0]), np.array([0.0]), {"tilt": np.array([m["tilt"]])},
                             0.0, style, 10.0, worm.body_length)[0] for m in (upright, leaning)]
    assert scores[0] == 2.0
    assert scores[1] == pytest.approx(2.0 * math.exp(-0.5 * math.radians(30)))


def test_a_forward_walker_in_poor_style_still_beats_a_trial_that_left_the_physics():
    """The terms scale the distance: one that walks forward stays above 0 (what a blow-up
    scores), one that walks backwards is pushed further below it, and nothing overflows."""
    style = StyleParams(upright_weight=100.0, regularity_weight=100.0, smoothness_weight=100.0)
    measures = {k: np.array([3.0, 3.0, 0.0]) for k in ("tilt", "closure", "jerk")}
    score = styled_fitness(np.array([0.5, -0.5, 0.0]), np.zeros(3), measures, 0.0, style, 30.0,
                           1.0)
    assert np.isfinite(score).all()
    assert score[0] > 0 == score[2] and score[1] < -0.5


def test_a_stick_that_falls_over_is_tilted_and_a_triangle_that_stands_is_not():
    """Real rollouts, no muscles: a leaning stick topples, a wide triangle stays up."""
    stick = model_of("point 0 0\npoint 0.3 1\nline 0 1\n")
    triangle = model_of("point 0 0\npoint 1 0\npoint 0.5 0.4\nline 0 1\nline 1 2\nline 0 2\n")
    fell = rollout(stick, None, [flat_terrain()], 3.0).style
    stood = rollout(triangle, None, [flat_terrain()], 3.0).style
    assert math.degrees(fell["worst_tilt"][0]) > 60 and math.degrees(stood["worst_tilt"][0]) < 2


def test_a_stride_that_repeats_has_a_small_closure_error_and_one_that_does_not_a_large_one(worm):
    rng = np.random.default_rng(3)
    t = np.arange(200) / 10.0                       # 20 s at 10 Hz
    legs = np.zeros((len(t), worm.n_points, 2))
    legs[:, 0, 0] = 0.1 * np.sin(2 * math.pi * t / 1.3)      # a stride of 1.3 s
    legs[:, 2, 1] = 0.05 * np.cos(2 * math.pi * t / 1.3)
    periodic = watch_moves(worm, worm.points + legs)
    wander = np.cumsum(rng.normal(0, 0.01, legs.shape), axis=0)
    irregular = watch_moves(worm, worm.points + wander)
    assert periodic["closure"] < 0.01 < irregular["closure"]
    style = StyleParams(regularity_weight=1.0)
    measures = {"closure": np.array([periodic["closure"], irregular["closure"]])}
    score = styled_fitness(np.array([1.0, 1.0]), np.zeros(2), measures, 0.0, style, 20.0,
                           worm.body_length)
    assert score[0] > score[1]


def test_smoothness_measures_the_jerk_of_the_centre_of_mass(worm):
    t = np.arange(300) / 10.0
    steady = np.stack([0.2 * t, np.zeros_like(t)], axis=1)              # constant speed
    bob = steady + np.stack([np.zeros_like(t), 0.02 * np.sin(2 * math.pi * t)], axis=1)
    lurch = steady + np.stack([0.05 * (t % 1.0 < 0.5), np.zeros_like(t)], axis=1)
    poses = [worm.points] * len(t)
    smooth, bobbing, lurching = (watch_moves(worm, poses, path) for path in (steady, bob, lurch))
    assert smooth["jerk"] == pytest.approx(0, abs=1e-6)
    # A bob of amplitude A at frequency f has an rms jerk of A (2 pi f)^3 / sqrt 2.
    scale = math.sqrt(STANDARD_GRAVITY ** 3 / worm.body_length)
    expected = 0.02 * (2 * math.pi) ** 3 / math.sqrt(2) / scale
    assert bobbing["jerk"] == pytest.approx(expected, rel=0.1)
    assert lurching["jerk"] > bobbing["jerk"]
    style = StyleParams(smoothness_weight=0.1)
    measures = {"jerk": np.array([smooth["jerk"], bobbing["jerk"], lurching["jerk"]])}
    score = styled_fitness(np.ones(3), np.zeros(3), measures, 0.0, style, 30.0, worm.body_length)
    assert score[0] > score[1] > score[2]


# --- in a population's evaluation ------------------------------------------------------------

def genes_for(model, n, seed=2, hidden=4):
    length = genome_length(n_inputs(model), hidden, n_outputs(model))
    return random_genes(np.random.default_rng(seed), n, length)


def test_with_every_term_off_the_fitness_is_eq_14_bit_for_bit(worm):
    """The evaluation's fitness against eq. 14 computed from the same rollout, and a whole run
    with the terms given as 0 against the default one."""
    from creeper_addon.controller import network_for
    from creeper_addon.terrain import random_terrain
    settings = small(population=5, seconds=2.0)
    genes = genes_for(worm, 5)
    got, _, _ = evaluation.Evaluator(worm, settings, 1).evaluate(genes, 1)
    terrains = [random_terrain(settings.terrain, evaluation.terrain_seed(settings.seed, 1, k))
                for k in range(5)]
    result = rollout(worm, network_for(worm, genes, 4), terrains, 2.0, settings.physics,
                     settings.control, fall_angle=settings.fall_angle)
    expected = fitness(*trial_score(worm, result, 2.0), settings.energy_weight)
    assert np.array_equal(got, expected)
    zero = StyleParams(target_speed=0.0, upright_weight=0.0, regularity_weight=0.0,
                       smoothness_weight=0.0, speed_unit="bodies")
    plain = ev.evolve(ev.Evolution.start(worm, small()), workers=1)
    styled = ev.evolve(ev.Evolution.start(worm, small(style=zero)), workers=1)
    assert all(np.array_equal(a, b) for a, b in zip(plain.history, styled.history, strict=True))
    assert np.array_equal(plain.genes, styled.genes)


@pytest.mark.parametrize("style, measure", [
    (StyleParams(upright_weight=2.0), "tilt"),
    (StyleParams(regularity_weight=2.0), "closure"),
    (StyleParams(smoothness_weight=2.0), "jerk"),
])
def test_each_penalty_lowers_the_score_by_its_weight_times_its_measure(worm, style, measure):
    genes = genes_for(worm, 6, seed=4)
    plain = evaluation.Evaluator(worm, small(seconds=3.0), 1).evaluate_trials(genes, 0)
    styled = evaluation.Evaluator(worm, small(seconds=3.0, style=style), 1).evaluate_trials(
        genes, 0)
    measured, distance, energy = plain[3][measure], plain[1], plain[2]
    assert (measured > 0).all() and (distance > 0).any() and (distance < 0).any()
    factor = np.exp(-2.0 * measured)
    kept = np.where(distance >= 0, distance * factor, distance / factor)
    assert np.allclose(styled[0], kept - small().energy_weight * energy)
    assert (styled[0] <= plain[0]).all()


def test_a_target_speed_changes_which_individual_is_champion(worm):
    """The fastest of a population is not the champion once a slow speed is asked for: the one
    nearest the target is."""
    genes = genes_for(worm, 12, seed=6)
    settings = small(population=12, seconds=3.0, energy_weight=0.0)
    plain, distance, _, measures = evaluation.Evaluator(worm, settings, 1).evaluate_trials(
        genes, 0)
    goal = float(np.median(distance[distance > 0])) / 3.0 if (distance > 0).any() else 0.01
    styled = evaluation.Evaluator(worm, small(population=12, seconds=3.0, energy_weight=0.0,
                                              style=StyleParams(target_speed=goal)), 1)
    score = styled.evaluate(genes, 0)[0]
    assert np.argmax(score) == np.argmin(np.abs(distance - goal * 3.0))
    assert np.argmax(plain) == np.argmax(distance) != np.argmax(score)


# --- settings, flags and resume --------------------------------------------------------------

def test_style_settings_round_trip_and_bad_ones_are_named():
    s = small(style=StyleParams(target_speed=0.5, speed_unit="bodies", upright_weight=0.3))
    assert EvolveSettings.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    with pytest.raises(SettingsError, match="speed_unit must be one of metres, bodies"):
        EvolveSettings.from_dict({**s.to_dict(), "style": {"speed_unit": "knots"}})
    with pytest.raises(SettingsError, match="upright_weight -1"):
        small(style=StyleParams(upright_weight=-1.0)).check()
    # A checkpoint or genome from before the style terms has none of them: all off.
    old = s.to_dict()
    del old["style"]
    assert EvolveSettings.from_dict(old).style == StyleParams()


def test_flags_are_in_the_help_with_their_defaults():
    text = cli("--help").stdout
    for flag in ("--target-speed", "--speed-unit {metres,bodies}", "--upright-weight",
                 "--regularity-weight", "--smoothness-weight"):
        assert flag in text
    assert "default 0 = off" in text


@pytest.mark.parametrize("flags, message", [
    (["--speed-unit", "knots"], "invalid choice: 'knots'"),
    (["--upright-weight", "-1"], "upright_weight -1.0 must be from 0 to 100"),
    (["--target-speed", "nan"], "target_speed must be a number"),
])
def test_bad_style_flags_are_named_and_write_nothing(tmp_path, flags, message):
    model = tmp_path / "worm.txt"
    model.write_text(WORM)
    done = cli(model, "--out", tmp_path / "run", *flags)
    assert done.returncode == 2 and message in done.stderr
    assert "Traceback" not in done.stderr and not (tmp_path / "run").exists()


def test_a_resume_keeps_the_style_terms_and_refuses_other_ones(tmp_path):
    model = tmp_path / "worm.txt"
    model.write_text(WORM)
    out = tmp_path / "run"
    terms = ["--target-speed", "0.2", "--speed-unit", "bodies", "--upright-weight", "0.4",
             "--regularity-weight", "0.3", "--smoothness-weight", "0.01"]
    base = [model, "--out", out, "--population", "6", "--seconds", "1", "--seed", "5",
            "--hidden", "4", "--workers", "1"]
    first = cli(*base, "--generations", "2", *terms)
    assert first.returncode == 0, first.stderr
    again = cli(*base, "--generations", "3", "--resume")
    assert again.returncode == 0, again.stderr
    expected = {"target_speed": 0.2, "speed_unit": "bodies", "upright_weight": 0.4,
                "regularity_weight": 0.3, "smoothness_weight": 0.01}
    checkpoint = json.loads((out / "checkpoint.json").read_text())
    assert checkpoint["settings"]["style"] == expected
    assert json.loads((out / "best.json").read_text())["settings"]["style"] == expected
    whole = cli(*[str(a).replace(str(out), str(tmp_path / "whole")) for a in base],
                "--generations", "3", *terms)
    assert whole.returncode == 0, whole.stderr
    assert (json.loads((tmp_path / "whole" / "history.json").read_text())["fitness"]
            == json.loads((out / "history.json").read_text())["fitness"])
    refused = cli(*base, "--generations", "4", "--resume", "--upright-weight", "1")
    assert refused.returncode == 2
    assert "made with style upright_weight 0.4; cannot resume with 1.0" in refused.stderr


# --- why nothing walks -----------------------------------------------------------------------

def centipede_text(legs=40, spacing=0.06, height=0.12):
    """A 120-point centipede as a new user might draw it: a spine of `legs` points, each with a
    leg of two segments (knee, foot) braced to the next spine point; the spine's 39 segments
    and one muscle per leg (spine to foot) are its 79 muscles."""
    lines = ["name centipede"]
    lines += [f"point {k * spacing:.4f} {height:.4f}" for k in range(legs)]
    for k in range(legs):
        lines += [f"point {k * spacing + 0.03:.4f} {height / 2:.4f}", f"point {k * spacing:.4f} 0"]
    knee, foot = (lambda k: legs + 2 * k), (lambda k: legs + 2 * k + 1)
    lines += [f"muscle {k} {k + 1}" for k in range(legs - 1)]
    for k in range(legs):
        lines += [f"line {k} {knee(k)}", f"line {knee(k)} {foot(k)}", f"muscle {k} {foot(k)}"]
    lines += [f"line {k} {knee(k + 1)}" for k in range(legs - 1)]
    return "\n".join(lines) + "\n"


def test_a_centipede_that_scores_nothing_is_told_why(tmp_path):
    model = tmp_path / "centipede.txt"
    model.write_text(centipede_text())
    parsed = model_of(centipede_text())
    assert (parsed.n_points, parsed.n_muscles) == (120, 79)
    out = tmp_path / "run"
    done = cli(model, "--out", out, "--population", "8", "--generations", "2", "--seconds", "3",
               "--workers", "1", "--json")
    assert done.returncode == 0, done.stderr
    events = [json.loads(line) for line in done.stdout.splitlines()]
    generations = [e for e in events if e["event"] == "generation"]
    assert generations and all(e["best"] <= 0 for e in generations)
    first = generations[0]
    assert first["unphysical"] >= 0.5
    assert "broke the physics limits" in first["diagnosis"]
    assert "stiffer lines" in first["diagnosis"] and "fewer or weaker muscles" in first["diagnosis"]
    # Once on stderr for the cause, not every generation.
    assert done.stderr.count("warning: generation") == 1
    assert "stiffer lines" in done.stderr
    history = json.loads((out / "history.json").read_text())
    assert [s["diagnosis"] for s in history["summary"]] == [e["diagnosis"] for e in generations]
    assert history["summary"][0]["unphysical"] == first["unphysical"]


def test_every_generation_reports_shares_and_the_champion(worm, tmp_path):
    events = []
    run = ev.Evolution.start(worm, small(seconds=2.0))
    first_genes = run.genes.copy()
    ev.evolve(run, str(tmp_path), workers=1, report=events.append)
    generations = [e for e in events if e["event"] == "generation"]
    history = json.loads((tmp_path / "history.json").read_text())
    assert len(history["summary"]) == len(generations) == 3
    for event, record in zip(generations, history["summary"]):
        for share in ("fell", "unphysical", "backwards"):
            assert 0.0 <= event[share] <= 1.0 and event[share] == record[share]
        champion = event["champion"]
        assert set(champion) == {"speed", "body_speed", "tilt", "worst_tilt", "closure", "jerk"}
        assert champion["body_speed"] == pytest.approx(champion["speed"] / worm.body_length)
        assert 0 <= champion["tilt"] <= champion["worst_tilt"] <= 180
    # The first generation's numbers, from its population evaluated again.
    score, _, _, measures = evaluation.Evaluator(worm, run.settings, 1).evaluate_trials(
        first_genes, 0)
    champion = int(np.argmax(score))
    assert generations[0]["champion"]["speed"] == pytest.approx(measures["travel"][champion] / 2.0)
    assert generations[0]["champion"]["tilt"] == pytest.approx(
        math.degrees(measures["tilt"][champion]))
    assert generations[0]["backwards"] == pytest.approx(
        np.mean(~measures["unphysical"] & (measures["travel"] < 0)))
    resumed = ev.load_checkpoint(tmp_path / "checkpoint.json", worm)
    assert resumed.summaries == history["summary"]


def test_a_replay_scores_the_trajectory_with_the_genomes_style_terms(worm, tmp_path):
    """`simulate --genome` of a genome from a styled run: TRAJ.json's fitness has its terms."""
    from creeper_addon.genome import load_genome, make_genome, save_genome
    from creeper_addon.simulate import simulate_trajectory
    model, best, traj = tmp_path / "worm.txt", tmp_path / "best.json", tmp_path / "traj.json"
    model.write_text(WORM)
    styled = small(seconds=2.0, style=StyleParams(target_speed=0.01, upright_weight=3.0))
    save_genome(make_genome(worm, genes_for(worm, 1, seed=4)[0], 4, 0.0, 0, styled.to_dict()),
                best)
    replayed = subprocess.run([sys.executable, "-m", "creeper_addon", "simulate", model,
                               "--genome", best, "--seconds", "2", "--out", traj],
                              cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert replayed.returncode == 0, replayed.stderr
    genome = load_genome(best, worm)
    assert genome.style == styled.style
    plain = simulate_trajectory(worm, genome.controller(), flat_terrain(), 2.0, 10.0,
                                genome.physics, genome.control, genome.fall_angle,
                                genome.energy_weight)
    assert json.loads(traj.read_text())["fitness"] < plain["fitness"] - 0.01

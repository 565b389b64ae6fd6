"""The final re-evaluation: after the last generation its fittest walk fresh terrains again and
the best of them there becomes the run's champion; with none (the paper) the fittest does."""

import json
from pathlib import Path

import numpy as np
import pytest

from creeper_addon.controller import network_for
from creeper_addon.evaluation import terrain_seed
from creeper_addon.evolve import FINAL_GENERATION, Evolution, evolve, load_checkpoint
from creeper_addon.genome import load_genome
from creeper_addon.model import parse_model
from creeper_addon.settings import FINAL_CANDIDATES, EvolveSettings, SettingsError
from creeper_addon.simulate import rollout, trial_score
from creeper_addon.terrain import LEVEL_UNTIL, TerrainParams, random_terrain


def dropped_worm():
    """The test worm drawn 30 cm above the random terrain past its level start, so that where
    it lands (each terrain's bumps) changes how far it gets: random terrain is level up to
    LEVEL_UNTIL, and there every trial of a worm is the same."""
    lines = (Path(__file__).parent / "worm.txt").read_text().splitlines()
    moved = [f"point {float(w[1]) + LEVEL_UNTIL + 0.5:g} {float(w[2]) + 0.3:g}"
             if (w := line.split()) and w[0] == "point" else line for line in lines]
    return parse_model("\n".join(moved) + "\n", "worm.txt")[0]


WORM = dropped_worm()


def settings(**kw):
    return EvolveSettings(**{"population": 16, "generations": 1, "seconds": 2.0, "seed": 3,
                             "hidden": 4, "workers": 1, "backend": "numpy",
                             "terrain": TerrainParams(bump_height=0.2), **kw})


def scores(genes, s, generation):
    """Eq. 14 of each row of `genes` on the terrains of (seed, generation, row), by a rollout of
    its own (not the evaluator's)."""
    terrains = [random_terrain(s.terrain, terrain_seed(s.seed, generation, k))
                for k in range(len(genes))]
    result = rollout(WORM, network_for(WORM, genes, s.hidden), terrains, s.seconds, s.physics,
                     s.control, fall_angle=s.fall_angle)
    distance, energy = trial_score(WORM, result, s.seconds)
    return distance - s.energy_weight * energy


def test_the_champion_is_the_fittest_that_walks_best_on_fresh_terrains():
    s = settings(final_trials=3)
    population = Evolution.start(WORM, s).genes
    fitness = scores(population, s, 0)
    fittest = np.argsort(-fitness, kind="stable")[:FINAL_CANDIDATES]
    again = scores(np.repeat(population[fittest], 3, axis=0), s, FINAL_GENERATION)
    expected = fittest[int(np.argmax(again.reshape(-1, 3).mean(axis=1)))]
    assert expected != fittest[0]          # the seed is one where the luckiest is not the best
    run = evolve(Evolution.start(WORM, s))
    assert run.best["index"] == expected
    assert np.array_equal(run.best["genes"], population[expected])
    assert run.best["fitness"] == pytest.approx(fitness[expected], abs=1e-12)
    paper = evolve(Evolution.start(WORM, settings(final_trials=0)))
    assert paper.best["index"] == fittest[0]


def test_a_finished_run_resumed_for_more_generations_ends_with_the_uninterrupted_champion(
        tmp_path):
    whole = evolve(Evolution.start(WORM, settings(generations=4)), str(tmp_path / "whole"))
    evolve(Evolution.start(WORM, settings(generations=2)), str(tmp_path / "part"))
    part = load_checkpoint(tmp_path / "part" / "checkpoint.json", WORM)
    part.settings.generations = 4
    resumed = evolve(part, str(tmp_path / "part"))
    assert resumed.best["index"] == whole.best["index"]
    assert np.array_equal(resumed.best["genes"], whole.best["genes"])
    for folder in ("whole", "part"):
        genome = load_genome(tmp_path / folder / "best.json", WORM)
        assert np.array_equal(genome.genes, whole.best["genes"])
        assert genome.settings["final_trials"] == settings().final_trials


def test_final_trials_are_checked_and_old_settings_hand_over_the_fittest():
    with pytest.raises(SettingsError, match="final_trials must be a whole number >= 0"):
        settings(final_trials=-1).check()
    with pytest.raises(SettingsError, match="final_trials"):
        settings(final_trials=1.5).check()
    recorded = settings().to_dict()
    assert EvolveSettings.from_dict(json.loads(json.dumps(recorded))) == settings()
    del recorded["final_trials"]
    assert EvolveSettings.from_dict(recorded).final_trials == 0
    assert EvolveSettings().final_trials > 0

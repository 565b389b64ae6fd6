"""A trial that ends at its fall (rollout's end_at_fall, as evolution scores trials): the fallen
leave it as they fell, the standing walk on exactly as before, and nothing a fitness reads
changes but what the fallen did on the ground."""

import numpy as np
import pytest

from creeper_addon.bundled import bundled_model_path
from creeper_addon.controller import DEFAULT_HIDDEN, genome_length_for, network_for, random_genes
from creeper_addon.evolve import CheckpointError, Evolution
from creeper_addon.model import read_model
from creeper_addon.replay import random_network
from creeper_addon.settings import EvolveSettings
from creeper_addon.simulate import (rollout, simulate_trajectory, trial_measures,
                                    trial_score)
from creeper_addon.style import StyleParams, StyleWatch, styled_fitness
from creeper_addon.terrain import TerrainParams, random_terrain

SECONDS = 4.0


@pytest.fixture(scope="module")
def bipeds():
    """Random networks on the biped, most of which fall at different moments, a few not."""
    model, _ = read_model(bundled_model_path("biped"))
    network = random_network(model, seed=1, n=16)
    terrains = [random_terrain(TerrainParams(bump_height=0.05), 40 + k) for k in range(16)]
    whole = rollout(model, network, terrains, SECONDS, fall_angle=45.0)
    ended = rollout(model, network, terrains, SECONDS, fall_angle=45.0, end_at_fall=True)
    return model, network, terrains, whole, ended


def test_a_fall_is_the_same_fall_whether_or_not_the_trial_ends_there(bipeds):
    model, _, _, whole, ended = bipeds
    assert 2 <= whole.fell.sum() <= 14, "the batch needs both fallen and standing"
    for field in ("fell", "fell_at", "distance", "energy"):
        np.testing.assert_array_equal(getattr(ended, field), getattr(whole, field), field)


def test_the_standing_walk_to_the_end_as_in_a_trial_that_goes_on(bipeds):
    _, _, _, whole, ended = bipeds
    up = ~whole.fell
    np.testing.assert_array_equal(ended.final.motion[:, up], whole.final.motion[:, up])
    np.testing.assert_array_equal(ended.final.contact[up], whole.final.contact[up])
    for field in ("travel", "spent"):
        np.testing.assert_array_equal(getattr(ended, field)[up], getattr(whole, field)[up])
    for name in StyleWatch.MEASURES:
        np.testing.assert_array_equal(ended.style[name][up], whole.style[name][up], name)


def test_the_fallen_are_left_as_they_were_at_the_control_step_they_fell(bipeds):
    """Each fallen individual's end equals a trial of the same batch cut off at its fall: its
    state, travel and spent energy then, not what its body did on the ground afterwards."""
    model, network, terrains, whole, ended = bipeds
    for k in np.flatnonzero(whole.fell)[:4]:
        cut = rollout(model, network, terrains, whole.fell_at[k], fall_angle=45.0)
        np.testing.assert_array_equal(ended.final.motion[:, k], cut.final.motion[:, k])
        assert ended.travel[k] == cut.travel[k] != whole.travel[k]
        assert ended.spent[k] == cut.spent[k] < whole.spent[k]


def test_a_recorded_rollout_cannot_end_at_the_fall(bipeds):
    model, network, terrains, _, _ = bipeds
    with pytest.raises(ValueError, match="runs to its end"):
        rollout(model, network, terrains, 0.1, record_fps=30, fall_angle=45.0, end_at_fall=True)


def test_a_run_that_scored_trials_to_their_end_is_refused_not_resumed():
    """A version-4 checkpoint's run scored a fall that later left the physics 0: continued under
    today's rule it would not go on as it would have."""
    model, _ = read_model(bundled_model_path("crawler"))
    run = Evolution.start(model, EvolveSettings(population=4, generations=1))
    run.advance(np.arange(4.0))
    old_run = {**run.checkpoint({}), "version": 4}
    with pytest.raises(CheckpointError, match="version 4 is not supported.*scored their trials"):
        Evolution.from_checkpoint(old_run, model)


def test_simulate_scores_a_take_as_evolution_scores_its_trial_fallen_or_not(bipeds):
    """The replay's fitness is the trial's that ends at the fall, whether the take fell or not."""
    model, _, terrains, whole, _ = bipeds
    genes = random_genes(np.random.default_rng(1), 16, genome_length_for(model, DEFAULT_HIDDEN))
    fell = []
    for k in (int(np.flatnonzero(whole.fell)[0]), int(np.flatnonzero(~whole.fell)[0])):
        one = network_for(model, genes[k:k + 1], DEFAULT_HIDDEN)
        take = simulate_trajectory(model, one, terrains[k], SECONDS, 30, fall_angle=45.0,
                                   energy_weight=0.001)
        trial = rollout(model, one, [terrains[k]], SECONDS, fall_angle=45.0, end_at_fall=True)
        expected = styled_fitness(*trial_score(model, trial, SECONDS),
                                  trial_measures(model, trial, SECONDS), 0.001, StyleParams(),
                                  SECONDS, model.body_length)[0]
        assert take["fitness"] == expected
        fell.append(take["fell"])
    assert fell == [True, False]

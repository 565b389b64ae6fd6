"""The unbundled test creatures (tests/creatures/) are sound models: each validates without a
warning, stands on flat ground while its muscles hold their drawn length, and stays within the
physics' limits under random networks on rough ground."""

from pathlib import Path

import numpy as np
import pytest

from creeper_addon.controller import genome_length, n_inputs, n_outputs, network_for, random_genes
from creeper_addon.settings import EvolveSettings
from creeper_addon.model import read_model
from creeper_addon.simulate import rollout, stayed_physical
from creeper_addon.terrain import flat_terrain, random_terrain

CREATURES = sorted((Path(__file__).parent / "creatures").glob("*.txt"))


def test_there_are_at_least_six_of_varied_size_and_muscles():
    models = [read_model(p)[0] for p in CREATURES]
    assert len(models) >= 6
    sizes = [m.body_length for m in models]
    assert min(sizes) <= 0.25 and max(sizes) >= 3.0, "from about 20 cm to 3 m"
    muscles = [m.n_muscles for m in models]
    assert min(muscles) <= 2 and max(muscles) >= 20


@pytest.mark.parametrize("path", CREATURES, ids=lambda p: p.stem)
def test_a_test_creature_validates_stands_and_survives_random_networks(path):
    model, warnings = read_model(path)
    assert warnings == []
    s = EvolveSettings()
    still = rollout(model, None, [flat_terrain()], 5.0, s.physics, s.control,
                    fall_angle=s.fall_angle)
    assert not still.fell[0] and stayed_physical(model, still, 5.0)[0]
    assert abs(still.travel[0]) < 0.05 * model.body_length, "it stands where it was set down"
    n = 16
    genes = random_genes(np.random.default_rng(3), n,
                         genome_length(n_inputs(model), s.hidden, n_outputs(model)))
    driven = rollout(model, network_for(model, genes, s.hidden),
                     [random_terrain(s.terrain, k) for k in range(n)], 5.0, s.physics, s.control,
                     fall_angle=s.fall_angle)
    assert np.isfinite(driven.final.motion).all()
    assert stayed_physical(model, driven, 5.0).mean() >= 0.75, "random networks rarely break it"

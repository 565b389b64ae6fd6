"""The genetic operators against the paper's equations (§5.2, eqs. 15-20) and the 16-bit code."""

import numpy as np
import pytest

from creeper_addon import ga
from creeper_addon.codes import CODE_MAX, decode, encode

# Chi-square critical values at p = 0.001, by degrees of freedom: a correct sampler fails a test
# once in a thousand seeds; these tests use fixed seeds, so they are deterministic.
CHI2_999 = {3: 16.27, 4: 18.47, 15: 37.70}


def chi_square(counts, expected):
    counts, expected = np.asarray(counts, float), np.asarray(expected, float)
    return float(np.sum((counts - expected) ** 2 / expected))


def test_code_round_trips_and_spans_minus_one_to_one():
    codes = np.arange(CODE_MAX + 1, dtype=np.uint16)
    values = decode(codes)
    assert values[0] == -1.0 and values[-1] == 1.0
    assert np.all(np.diff(values) > 0)
    assert np.array_equal(encode(values), codes)
    v = np.random.default_rng(0).uniform(-1, 1, 100_000)
    assert np.max(np.abs(decode(encode(v)) - v)) <= 1.0 / CODE_MAX + 1e-15
    assert encode([-5.0, 5.0]).tolist() == [0, CODE_MAX]


def test_selection_frequencies_match_eq_15():
    fitness = np.array([1.0, 2.0, 3.0, 4.0, 0.0, -1.5])
    n = 200_000
    draws = ga.select_parents(fitness, n // 2, np.random.default_rng(1)).ravel()
    counts = np.bincount(draws, minlength=len(fitness))
    # Negative and zero fitness: clamped at 0, never selected.
    assert counts[4] == 0 and counts[5] == 0
    expected = n * fitness[:4] / fitness[:4].sum()
    assert chi_square(counts[:4], expected) < CHI2_999[3]


def test_selection_probabilities_rule_for_negative_fitness():
    p = ga.selection_probabilities([-2.0, 3.0, 1.0, -0.5])
    assert p.tolist() == [0.0, 0.75, 0.25, 0.0]
    assert ga.selection_probabilities([-2.0, -1.0, 0.0]).tolist() == [1 / 3] * 3
    assert ga.selection_probabilities([np.nan, 2.0]).tolist() == [0.0, 1.0]
    draws = ga.select_parents([-3.0, -2.0, -1.0, -4.0, -5.0], 50_000,
                              np.random.default_rng(2)).ravel()
    counts = np.bincount(draws, minlength=5)
    assert chi_square(counts, [len(draws) / 5] * 5) < CHI2_999[4]


def test_crossover_switches_parent_at_rate_mu_cross():
    rng = np.random.default_rng(3)
    c, g = 400, 5_000
    p1 = np.zeros((c, g), np.uint16)
    p2 = np.full((c, g), CODE_MAX, np.uint16)
    mu = 0.002
    child = ga.crossover(p1, p2, rng, mu)
    assert np.all((child == 0) | (child == CODE_MAX))
    source = (child == CODE_MAX).astype(int)
    # A switch point is where the source differs from the previous weight's (parent 1 before
    # the first weight).
    switches = np.diff(np.concatenate([np.zeros((c, 1), int), source], axis=1), axis=1) != 0
    k, n = switches.sum(), switches.size
    z = (k - n * mu) / np.sqrt(n * mu * (1 - mu))
    assert abs(z) < 4, (k, n * mu)
    # Between switch points a child copies one parent: runs, not a weight-by-weight mix.
    assert k < n * mu * 1.2


def test_crossover_starts_from_parent_one_and_mixes_real_parents():
    rng = np.random.default_rng(4)
    p1 = rng.integers(0, CODE_MAX + 1, (50, 300), dtype=np.uint16)
    p2 = rng.integers(0, CODE_MAX + 1, (50, 300), dtype=np.uint16)
    assert np.array_equal(ga.crossover(p1, p2, rng, 0.0), p1)
    assert np.array_equal(ga.crossover(p1, p2, rng, 1.0)[:, ::2], p2[:, ::2])
    mixed = ga.crossover(p1, p2, rng, 0.05)
    assert np.all((mixed == p1) | (mixed == p2))
    assert np.any(mixed != p1)


def test_each_mutation_flips_exactly_one_bit_at_rate_mu_mut():
    rng = np.random.default_rng(5)
    genes = rng.integers(0, CODE_MAX + 1, (500, 400), dtype=np.uint16)
    mu = 0.1
    out = ga.mutate(genes, rng, mu)
    assert out.dtype == np.uint16
    diff = genes ^ out
    popcount = np.unpackbits(diff.view(np.uint8).reshape(*diff.shape, 2), axis=-1).sum(-1)
    assert set(np.unique(popcount).tolist()) == {0, 1}
    k, n = int((popcount == 1).sum()), popcount.size
    assert abs((k - n * mu) / np.sqrt(n * mu * (1 - mu))) < 4
    bit = np.log2(diff[diff != 0].astype(float)).astype(int)
    counts = np.bincount(bit, minlength=16)
    assert chi_square(counts, [k / 16] * 16) < CHI2_999[15]


def test_elites_survive_bit_for_bit_and_children_are_varied():
    rng = np.random.default_rng(6)
    genes = rng.integers(0, CODE_MAX + 1, (20, 64), dtype=np.uint16)
    fitness = rng.normal(size=20)
    fitness[7] = fitness[11] = fitness.max() + 1.0     # a tie: the lower index ranks first
    out = ga.next_generation(genes, fitness, rng, mu_cross=0.001, mu_mut=1.0, n_elite=3)
    assert out.shape == genes.shape and out.dtype == np.uint16
    top = np.argsort(-fitness, kind="stable")[:3]
    assert top[:2].tolist() == [7, 11]
    assert np.array_equal(out[:3], genes[top])
    # With mu_mut = 1 every weight of every child has one bit flipped: no child equals a parent.
    for child in out[3:]:
        assert not np.any(np.all(child == genes, axis=1))


def test_next_generation_prefers_the_fit_and_is_reproducible():
    genes = np.repeat(np.arange(10, dtype=np.uint16)[:, None] * 1000, 32, axis=1)
    fitness = np.array([0, 0, 0, 0, 0, 0, 0, 0, 0, 10.0])
    a = ga.next_generation(genes, fitness, np.random.default_rng(7), mu_mut=0.0)
    b = ga.next_generation(genes, fitness, np.random.default_rng(7), mu_mut=0.0)
    assert np.array_equal(a, b)
    # Only individual 9 has positive fitness: it leads the elites and every child descends from it.
    assert np.all(a[0] == 9000) and np.all(a[3:] == 9000)


@pytest.mark.parametrize("n_elite", [0, 3, 25])
def test_population_size_is_kept(n_elite):
    rng = np.random.default_rng(8)
    genes = rng.integers(0, CODE_MAX + 1, (10, 16), dtype=np.uint16)
    out = ga.next_generation(genes, rng.normal(size=10), rng, n_elite=n_elite)
    assert out.shape == (10, 16)

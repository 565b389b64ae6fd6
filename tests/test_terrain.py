"""Terrain: random ground from named parameters and a seed, flat ground and polyline files."""

import json
import math

import numpy as np
import pytest

from creeper_addon.terrain import (BLEND, LEVEL_UNTIL, TERRAIN_END, TERRAIN_SPACING,
                                   TERRAIN_START, Terrain, TerrainBatch, TerrainError,
                                   TerrainParams, flat_terrain, load_terrain, random_terrain,
                                   terrain_from_spec)


def test_same_seed_same_ground_other_seed_other_ground():
    params = TerrainParams(bump_height=0.2, roughness=0.5)
    a, b, c = random_terrain(params, 4), random_terrain(params, 4), random_terrain(params, 5)
    assert np.array_equal(a.points, b.points)
    assert not np.array_equal(a.points, c.points)


def test_parameters_shape_the_ground():
    def bumpiness(**kw):
        y = random_terrain(TerrainParams(**kw), 1).height_at(np.linspace(5, 100, 2000))
        return np.std(np.diff(y))
    assert bumpiness(bump_height=0.0) == 0
    assert bumpiness(bump_height=0.2) > bumpiness(bump_height=0.05)
    assert bumpiness(bump_height=0.1, roughness=1.0) > bumpiness(bump_height=0.1, roughness=0.0)
    sloped = random_terrain(TerrainParams(bump_height=0.0, slope=10), 1)
    assert sloped.height_at(52.0) == pytest.approx(50 * np.tan(np.radians(10)))


def test_random_ground_starts_level_and_reaches_far():
    t = random_terrain(TerrainParams(bump_height=0.5), 9)
    assert np.allclose(t.height_at(np.linspace(-20, 2, 200)), 0)
    # 14 m/s (far past a sprinting human) for 30 s stays on it; so does a flat trial.
    assert t.x[0] < -10 and t.x[-1] >= 14 * 30 and flat_terrain().x[-1] >= 14 * 30


def test_terrain_files_load_and_bad_ones_say_why(tmp_path):
    good = tmp_path / "ground.json"
    good.write_text(json.dumps({"points": [[-5, 0], [0, 0.5], [10, -1]]}))
    t = terrain_from_spec(str(good), 0)
    assert t.height_at(5.0) == pytest.approx(-0.25)
    marked = tmp_path / "marked.json"       # with the byte-order mark Windows editors write
    marked.write_bytes(b"\xef\xbb\xbf" + good.read_bytes())
    assert np.array_equal(load_terrain(marked).points, t.points)
    cases = {"notjson.json": ("{points", "not a valid terrain file"),
             "order.json": ('{"points": [[0, 0], [0, 1]]}', "x must increase"),
             "shape.json": ('{"points": [[0, 0, 1]]}', 'expected {"points"'),
             "short.json": ('{"points": [[0, 0]]}', "at least two"),
             "list.json": ("[1, 2]", "expected a JSON object"),
             "far.json": ('{"points": [[-1e12, 0], [1e12, 0]]}',
                          r"point 0 \(-1e\+12, 0\) lies more than 1e\+06 m from the origin")}
    for name, (text, message) in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(TerrainError, match=message):
            load_terrain(tmp_path / name)
    with pytest.raises(TerrainError, match="cannot read terrain"):
        load_terrain(tmp_path / "missing.json")


def test_batch_heights_match_each_polyline():
    terrains = [flat_terrain(), random_terrain(TerrainParams(bump_height=0.3, roughness=1), 2),
                load_like([[-3, 0], [-2.9, 1], [0.05, -1], [0.06, 2], [50, 0]])]
    batch = TerrainBatch(terrains)
    x = np.random.default_rng(0).uniform(-3, 45, size=(3, 500))
    expected = np.stack([t.height_at(row) for t, row in zip(terrains, x)])
    assert np.allclose(batch.height_at(x), expected, atol=1e-12)


def load_like(points):
    return Terrain(points)


@pytest.mark.parametrize("change,message", [
    ({"bump_height": 1e300}, "bump height 1e.300 must be from 0 to 100 m"),
    ({"bump_height": float("nan")}, "bump height nan"),
    ({"bump_length": 1e5}, "bump length 100000.0 must be from 0.1 to 10000 m"),
])
def test_random_terrain_parameters_out_of_range_are_refused(change, message):
    with pytest.raises(TerrainError, match=message):
        TerrainParams(**change).check()


def plain_random_ground(params, seed):
    """Random terrain as its docstring defines it, every term computed anew for one terrain."""
    rng = np.random.default_rng(np.random.SeedSequence([0x7e4a, int(seed) & 0xFFFFFFFFFFFFFFFF]))
    x = np.arange(TERRAIN_START, TERRAIN_END + TERRAIN_SPACING / 2, TERRAIN_SPACING)

    def value_noise(spacing):
        knots = rng.standard_normal(int(math.ceil((x[-1] - x[0]) / spacing)) + 2)
        s = (x - x[0]) / spacing
        k = np.floor(s).astype(np.int64)
        w = 0.5 - 0.5 * np.cos(np.pi * (s - k))
        return knots[k] * (1 - w) + knots[k + 1] * w

    big, small = value_noise(params.bump_length), value_noise(params.bump_length / 4)
    r = params.roughness
    height = params.bump_height * (math.sqrt(1 - r * r) * big + r * small)
    ramp = np.clip((x - LEVEL_UNTIL) / BLEND, 0.0, 1.0)
    height *= ramp * ramp * (3 - 2 * ramp)
    height += math.tan(math.radians(params.slope)) * np.maximum(x - LEVEL_UNTIL, 0.0)
    return np.column_stack([x, height])


@pytest.mark.parametrize("params", [
    TerrainParams(), TerrainParams(bump_height=0.3, roughness=1.0),
    TerrainParams(bump_length=0.1, slope=-30, roughness=0.0),
    TerrainParams(bump_length=3.7, slope=12.5, bump_height=2.0),
    TerrainParams(bump_length=1e4, roughness=0.77)])
def test_random_ground_is_its_value_noise_bit_for_bit_whatever_was_drawn_before(params):
    # What a run computes once for all its terrains (the easing between knots, the level start)
    # gives each terrain the very bits computed for it alone, in any order of seeds and params.
    for seed in (0, 77, 2**63 + 5, -3):
        random_terrain(TerrainParams(bump_length=2.0), seed + 1)
        assert np.array_equal(random_terrain(params, seed).points,
                              plain_random_ground(params, seed))

"""Terrain: random ground from named parameters and a seed, flat ground and polyline files."""

import json

import numpy as np
import pytest

from creeper_addon.terrain import (TerrainBatch, TerrainError, TerrainParams,
                                   flat_terrain, load_terrain, random_terrain, terrain_from_spec)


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
    from creeper_addon.terrain import Terrain
    return Terrain(points)


@pytest.mark.parametrize("change,message", [
    ({"bump_height": 1e300}, "bump height 1e.300 must be from 0 to 100 m"),
    ({"bump_height": float("nan")}, "bump height nan"),
    ({"bump_length": 1e5}, "bump length 100000.0 must be from 0.1 to 10000 m"),
])
def test_random_terrain_parameters_out_of_range_are_refused(change, message):
    with pytest.raises(TerrainError, match=message):
        TerrainParams(**change).check()

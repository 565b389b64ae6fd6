"""Where a bake is built: the drawing plane in the creature's local space, in scene units."""

import numpy as np
import pytest

from creeper_addon.bake_space import MIN_SIZE, creature_size, in_scene_units, to_local
from creeper_addon.model import Model


def biped_like():
    points = np.array([[0.0, 1.0], [0.4, 1.0], [0.2, 1.3], [-0.1, 0.0], [0.5, 0.0]])
    lines = np.array([[0, 1], [1, 2], [2, 0], [0, 3], [1, 4]])
    return Model(name="t", points=points, lines=lines, mass=np.ones(5), rigidity=np.ones(5),
                 muscle=np.zeros(5, bool))


def test_the_drawing_plane_is_local_xz():
    local = to_local(np.array([[[1.0, 2.0], [3.0, 4.0]]]), y=-0.5)
    assert local.shape == (1, 2, 3)
    assert np.array_equal(local[0], [[1.0, -0.5, 2.0], [3.0, -0.5, 4.0]])


def test_metres_become_scene_units():
    model = biped_like()
    frames = np.arange(2 * 10, dtype=float).reshape(2, 10)     # (F, P·2) as the engine records
    terrain = [[-10.0, 0.0], [10.0, 1.0]]
    # A unit of 10 cm: ten units to the metre.
    scaled, frames_units, terrain_units = in_scene_units(model, frames, terrain, 0.1)
    assert np.allclose(scaled.points, model.points * 10)
    assert frames_units.shape == (2, 5, 2) and np.allclose(frames_units[1, 2], [140.0, 150.0])
    assert np.allclose(terrain_units, [[-100.0, 0.0], [100.0, 10.0]])
    assert np.array_equal(model.points[0], [0.0, 1.0]), "the engine's model is left as it was"


def test_a_creatures_size_is_its_larger_extent_and_never_below_ten_centimetres():
    model = biped_like()
    assert creature_size(model, 1.0) == pytest.approx(1.3)
    tiny = Model(name="t", points=model.points * 0.01, lines=model.lines, mass=model.mass,
                 rigidity=model.rigidity, muscle=model.muscle)
    assert creature_size(tiny, 1.0) == pytest.approx(MIN_SIZE)
    assert creature_size(tiny, 0.01) == pytest.approx(MIN_SIZE / 0.01)   # in centimetre units

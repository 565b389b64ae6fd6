"""The fall rule's body test (issue 17): a body point that brushes the ground is no fall, one that
rests there for FALL_REST_S is, on both backends."""

import os

import numpy as np
import pytest

from creeper_addon.evolve import CheckpointError, Evolution
from creeper_addon.model import parse_model, read_model
from creeper_addon.settings import EvolveSettings
from creeper_addon.simulate import FALL_REST_S, ControlParams, rollout, upper_points
from creeper_addon.terrain import flat_terrain

from tests.test_backend import ROOT, both, needs_numba, population

NODDER = ("point 0 0\npoint 0.4 0\npoint 0.2 0.3\npoint 0.6 0.2 0.2\n"
          "line 0 1\nline 1 2\nline 2 0\nline 1 3\nmuscle 2 3\n")
"""A stiff triangle standing on two feet, and a head hung from the front foot that a muscle
from the hip swings down to the ground (longer) and up again (shorter)."""
NECK = ControlParams(max_ratio=1.8)
"""The neck's room to grow, enough to lay the head on the ground."""


class Script:
    """A controller that drives every muscle by `output(t)`, whatever it senses."""

    def __init__(self, output):
        self.output = output

    def forward(self, inputs, time_s):
        return np.full((len(inputs), 1), self.output(time_s))


def head_down_at(result):
    touch = result.touch[:, 0, 3]
    return np.flatnonzero(touch)[0] / 20 if touch.any() else None


def test_a_head_that_nods_to_the_ground_has_not_fallen_but_one_laid_there_has():
    model, _ = parse_model(NODDER)
    assert list(upper_points(model)) == [2, 3], "the head is drawn in the upper half"
    nod = Script(lambda t: 1.0 if 1.0 <= t < 1.5 else (-1.0 if 1.5 <= t < 2.0 else 0.0))
    lay = Script(lambda t: 1.0 if 1.0 <= t < 1.5 else 0.0)
    nodded, laid = (rollout(model, script, [flat_terrain(model)], 6.0, control=NECK,
                            record_fps=20, fall_angle=60.0) for script in (nod, lay))
    touched = nodded.touch[:, 0, 3]
    assert touched.any() and not touched[-20:].any(), "the head touched, then lifted"
    assert not nodded.fell[0]
    assert laid.touch[-20:, 0, 3].any(), "the head stays down"
    assert laid.fell[0]
    assert laid.fell_at[0] == pytest.approx(head_down_at(laid) + FALL_REST_S, abs=0.1)


@needs_numba
def test_the_backends_agree_on_bodies_that_brush_the_ground_and_bodies_that_rest_on_it():
    """The untuned bug's random networks: some nod its head or knees to the ground and walk on,
    some fall; the compiled fall watch counts each as numpy's does."""
    model, _ = read_model(os.path.join(ROOT, "tests", "creatures", "bug.txt"))
    genes, terrains = population(model, 12, seed=3)
    reference, compiled = both(model, genes, terrains, 6.0, record_fps=20, fall_angle=60.0)
    np.testing.assert_array_equal(compiled.fell, reference.fell)
    np.testing.assert_array_equal(compiled.fell_at, reference.fell_at)
    brushed = reference.touch[:, :, upper_points(model)].any(axis=(0, 2))
    assert (brushed & ~reference.fell).any(), "a body touched the ground and did not fall"
    assert reference.fell.any()


@pytest.mark.parametrize("version, rule", [(5, "a touch at once"),
                                           (6, "a flat creature's sagging back")])
def test_a_run_scored_by_an_older_fall_rule_is_refused_not_resumed(version, rule):
    """Checkpoint version 5 counted a body point on the ground as a fall at once, version 6 also
    the back of a creature drawn lying flat: their fitnesses are not this rule's, so a resume is
    refused with a message that says what to do."""
    model, _ = parse_model(NODDER)
    run = Evolution.start(model, EvolveSettings(population=4, generations=1))
    run.advance(np.arange(4.0))
    with pytest.raises(CheckpointError, match=f"checkpoint version {version} is not supported "
                                              ".*scored their trials otherwise: evolve again"):
        Evolution.from_checkpoint({**run.checkpoint({}), "version": version}, model)


def creature(name):
    return read_model(os.path.join(ROOT, "tests", "creatures", f"{name}.txt"))[0]


@pytest.mark.parametrize("name", ["seal", "inchworm", "snake"])
def test_a_creature_drawn_lying_flat_has_no_body_points_to_fall_on(name):
    assert upper_points(creature(name)).size == 0


@pytest.mark.parametrize("name", ["strider", "tripod", "bug", "giant"])
def test_a_legged_creature_falls_on_the_upper_half_of_its_height(name):
    model = creature(name)
    y = model.points[:, 1]
    upper_half = np.flatnonzero(y - y.min() > 0.5 * np.ptp(y))
    assert upper_half.size and list(upper_points(model)) == list(upper_half)


@needs_numba
def test_a_flat_creature_whose_back_lies_on_the_ground_has_not_fallen_on_either_backend():
    """Random networks press the inchworm's raised middle (5 cm up a 50 cm body) onto the ground
    for seconds; that is how it crawls, not a fall, and neither backend counts it."""
    model = creature("inchworm")
    genes, terrains = population(model, 12, seed=3)
    reference, compiled = both(model, genes, terrains, 6.0, record_fps=20, fall_angle=60.0)
    y = model.points[:, 1]
    back = np.flatnonzero(y - y.min() > 0.5 * np.ptp(y))
    lay = reference.touch[20:, :, back].sum(axis=0).max(axis=1) >= 2 * 20
    assert lay.sum() >= 3, "backs lay on the ground for 2 s of the last 5"
    assert not reference.fell.any()
    np.testing.assert_array_equal(compiled.fell, reference.fell)
    np.testing.assert_array_equal(compiled.fell_at, reference.fell_at)
    np.testing.assert_array_equal(compiled.distance, reference.distance)

"""§3.3's release rule: a point held on the ground lets go when the net force on it pulls it away
from the ground, counting the lines whose other end is held (or fixed) too; while that force
presses it into the ground it stays exactly where it touched (infinite friction)."""

import math

import numpy as np
import pytest

from creeper_addon.evolve import CheckpointError, Evolution
from creeper_addon.genome import GenomeError, genome_from_dict
from creeper_addon.model import parse_model
from creeper_addon.physics import Body, PhysicsParams, StepPlan, initial_state, step
from creeper_addon.settings import EvolveSettings
from creeper_addon.terrain import Terrain, TerrainBatch, flat_terrain


def world(model, terrain):
    params = PhysicsParams()
    body, ground = Body(model), TerrainBatch([terrain])
    return StepPlan(body, 1, params), ground, params, initial_state(body, ground, params)


def settle(state, plan, ground, params, seconds=0.5):
    for _ in range(round(seconds / params.dt)):
        state = step(state, plan, ground, params)
    return state


def run(state, plan, ground, params, seconds):
    """The states of every step for `seconds`."""
    states = []
    for _ in range(round(seconds / params.dt)):
        state = step(state, plan, ground, params)
        states.append(state)
    return states


# A foot of two points lying flat on the ground (heel 0, toe 1) under a fixed hip 2, with a
# muscle from the hip to the toe: both of the toe's lines end at a point that cannot move.
FOOT = """point 0.0 0.0 0.2
point 0.5 0.0 0.2
point 0.4 0.5 fixed
line 0 1
muscle 2 1
"""


def test_a_flat_foot_lets_go_of_the_end_its_muscle_lifts_and_keeps_the_other_down():
    model, _ = parse_model(FOOT)
    plan, ground, params, state = world(model, flat_terrain())
    state = settle(state, plan, ground, params)
    assert state.contact[0, :2].all(), "the foot lies held on the ground"
    heel = state.pos[:, 0, 0].copy()
    state.target_length[0, 1] = 0.8 * model.rest_length[1]      # the muscle pulls the toe up
    states = run(state, plan, ground, params, 0.5)
    assert not states[0].contact[0, 1], "the toe lets go at once"
    assert max(s.y[0, 1] for s in states) > 0.05, "and is lifted"
    assert all(s.contact[0, 0] and (s.pos[:, 0, 0] == heel).all() for s in states[:5]), \
        "the heel stays down, where it touched, while the toe starts to rise"


# A creature lying in a V-shaped valley with every point on the ground: a foot on either slope
# and a belly point at the bottom, joined by two bones along the slopes and a muscle across.
# (On flat ground no line of a creature lying flat can pull a point off the ground: every line
# lies along it. In the valley the muscle across pulls each foot off its slope.)
SLOPE = math.radians(30)
VALLEY = Terrain([[-5.0, 5.0 * math.tan(SLOPE)], [0.0, 0.0], [5.0, 5.0 * math.tan(SLOPE)]])
LYING = f"""point -0.4 {0.4 * math.tan(SLOPE):.6f} 0.5
point 0.0 0.0 1.0
point 0.4 {0.4 * math.tan(SLOPE):.6f} 0.5
line 0 1
line 1 2
muscle 0 2
"""


def lying_in_the_valley(ground_terrain=VALLEY, text=LYING):
    model, _ = parse_model(text)
    plan, ground, params, state = world(model, ground_terrain)
    state = settle(state, plan, ground, params)
    assert state.contact[0].all(), "every point lies held on the ground"
    return model, plan, ground, params, state


def centre_of_mass_y(model, state):
    return float((state.y[0] * model.mass).sum() / model.mass.sum())


def test_a_creature_lying_with_every_point_on_the_ground_gets_up_by_its_muscles():
    model, plan, ground, params, state = lying_in_the_valley()
    lying = centre_of_mass_y(model, state)
    state.target_length[0, 2] = 0.7 * model.rest_length[2]      # the muscle across contracts
    states = run(state, plan, ground, params, 1.0)
    assert not states[0].contact[0, [0, 2]].any(), "both feet let go of their slopes"
    assert centre_of_mass_y(model, states[-1]) > lying + 0.03, "it lifts itself"
    lifted = [s.y[0, 0] - VALLEY.height_at(s.x[0, 0]) for s in states[-30:]]
    assert min(lifted) > 0.05, "its feet stay off the ground"


def test_a_point_pushed_into_the_ground_stays_where_it_touched_however_hard_it_is_pushed():
    """The muscle across the valley lengthens and pushes each foot outwards, into its slope and
    along it (the push along the slope is cos 30° / sin 30° = 1.7 times the push into it, a 60°
    angle to the normal): no friction limit, no sliding."""
    model, plan, ground, params, state = lying_in_the_valley()
    held_at = state.pos.copy()
    state.target_length[0, 2] = 1.3 * model.rest_length[2]
    for s in run(state, plan, ground, params, 2.0):
        assert s.contact[0].all()
        assert (s.pos == held_at).all() and (s.vel == 0).all()


@pytest.mark.parametrize("ratio", [0.6, 1.4])
def test_a_creature_lying_flat_on_flat_ground_cannot_pull_itself_off_it(ratio):
    """Every line of a creature lying flat lies along the ground: its pulls and pushes have no
    part along the normal, and the ground holds every point where it lies."""
    flat = LYING.replace(f"{0.4 * math.tan(SLOPE):.6f}", "0.0")
    model, plan, ground, params, state = lying_in_the_valley(flat_terrain(), flat)
    held_at = state.pos.copy()
    state.target_length[0, 2] = ratio * model.rest_length[2]
    for s in run(state, plan, ground, params, 1.0):
        assert s.contact[0].all() and (s.pos == held_at).all()


def test_a_held_point_under_a_line_to_a_held_point_still_feels_gravity_and_stays():
    """Lines between held points at rest add nothing along the ground's normal: the foot from
    above, with its muscle at its drawn length, lies still for seconds."""
    model, _ = parse_model(FOOT)
    plan, ground, params, state = world(model, flat_terrain())
    state = settle(state, plan, ground, params)
    held_at = state.pos.copy()
    for s in run(state, plan, ground, params, 2.0):
        assert s.contact[0, :2].all() and (s.pos == held_at).all()
    assert np.isfinite(s.motion).all()


def test_a_run_or_gait_from_before_the_release_rule_is_refused_not_replayed():
    """Version 2 checkpoints and genomes were evolved under the old rule (a line between held
    points pulled on nothing): replayed now they would move differently."""
    model, _ = parse_model(FOOT.replace("fixed", "0.5"))
    run = Evolution.start(model, EvolveSettings(population=4, generations=1))
    run.advance(np.arange(4.0))
    old_run = {**run.checkpoint(), "version": 2}
    with pytest.raises(CheckpointError, match="checkpoint version 2 is not supported"):
        Evolution.from_checkpoint(old_run, model)
    old_gait = {**run.best_genome().to_dict(), "version": 2}
    with pytest.raises(GenomeError, match="genome version 2 is not supported .*evolve it again"):
        genome_from_dict(old_gait, model)


@pytest.mark.parametrize("slope_degrees", [20, 68])
def test_a_point_let_go_on_a_slope_and_moving_nearly_along_it_never_ends_below_it(slope_degrees):
    """A point let go lies where it was held, a rounding below the ground's line; if the next
    forces move it nearly along the slope and a little into it, the hit test must still see it
    start on the ground (its t is far below -ε on so flat an approach) and hold it."""
    angle = math.radians(slope_degrees)
    terrain = Terrain([[-20, 20 * math.tan(angle)], [20, -20 * math.tan(angle)]])
    model, _ = parse_model("point 0 0\npoint 0.1 0\nline 0 1\n")     # a stick along the slope
    params = PhysicsParams(gravity=0.0, drag=0.0)      # it moves as it was set moving
    along, into = np.array([math.cos(angle), -math.sin(angle)]), \
        -np.array([math.sin(angle), math.cos(angle)])
    n = 50
    body, ground = Body(model), TerrainBatch([terrain] * n)
    plan, state = StepPlan(body, n, params), initial_state(body, ground, params)
    x = np.linspace(-3, 3, n)[:, None] + 0.1 * along[0] * np.arange(2)
    state.pos[0] = x
    state.pos[1] = terrain.height_at(x) - 1e-14        # a rounding below, as if held there
    state.vel[:] = (0.03 * along + 1e-4 * into)[:, None, None]
    after = step(state, plan, ground, params)
    depth = terrain.height_at(after.x) - after.y
    assert depth.max() <= 1e-9 and after.contact.all()

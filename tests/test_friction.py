"""Finite ground friction (PhysicsParams.friction, Coulomb's law) against textbook mechanics: a
block on a slope of angle θ stays when tan θ < μ and slides down it with acceleration
g (sin θ - μ cos θ) when tan θ > μ; a block sliding on flat ground at speed v stops after
v² / (2 μ g). Infinite friction is the paper's sticky ground; the setting's file form."""

import json
import math

import numpy as np
import pytest

from creeper_addon.model import Model, parse_model
from creeper_addon.physics import Body, PhysicsParams, StepPlan, initial_state, step
from creeper_addon.cmd_evolve import settings_from_flags
from creeper_addon.settings import EvolveSettings, SettingsError
from creeper_addon.terrain import Terrain, TerrainBatch, TerrainParams, flat_terrain, \
    random_terrain

G = 9.81
BLOCK = "point 0 0\npoint 0.4 0\npoint 0.2 0.3\nline 0 1\nline 1 2\nline 2 0\n"
"""A rigid triangle standing on its base: the block."""


SLED = "point 0 0\npoint 1.0 0\npoint 0.5 0.1\nline 0 1\nline 1 2\nline 2 0\n"
"""A long low block, which does not tip over on a steep slope."""


def world(terrain, block=BLOCK, **params):
    model, _ = parse_model(block)
    params = PhysicsParams(drag=0.0, **params)
    body = Body(model)
    ground = TerrainBatch([terrain])
    return body, ground, params, StepPlan(body, 1, params), initial_state(body, ground, params)


def slope(theta):
    k = math.tan(theta)
    return Terrain([[-40, -40 * k], [40, 40 * k]])


def run(state, plan, ground, params, seconds):
    for _ in range(round(seconds / params.dt)):
        state = step(state, plan, ground, params)
    return state


def centre(state, body):
    return (state.pos[:, 0] * body.mass).sum(axis=1) / body.mass.sum()


@pytest.mark.parametrize("mu", [0.3, 0.8])
@pytest.mark.parametrize("tan_over_mu", [0.7, 1.3], ids=["tan<mu", "tan>mu"])
def test_a_block_on_a_slope_stays_when_tan_theta_is_below_mu_and_slides_at_g_sin_minus_mu_cos(
        mu, tan_over_mu):
    theta = math.atan(tan_over_mu * mu)
    body, ground, params, plan, state = world(slope(theta), friction=mu)
    state = run(state, plan, ground, params, 1.0)          # dropped 1 mm: lands and settles
    down_slope = np.array([-math.cos(theta), -math.sin(theta)])
    travel = []                                             # at 1, 2 and 3 s
    for _ in range(3):
        travel.append(centre(state, body) @ down_slope)
        state = run(state, plan, ground, params, 1.0)
    if tan_over_mu < 1:
        assert abs(travel[2] - travel[0]) < 1e-3 and state.contact[0, :2].all(), \
            "it stays, held on its base"
    else:
        # Constant acceleration: s(t + 1) - 2 s(t) + s(t - 1) = a (1 s)².
        acceleration = travel[2] - 2 * travel[1] + travel[0]
        assert acceleration == pytest.approx(G * (math.sin(theta) - mu * math.cos(theta)),
                                             rel=0.01)
        assert not state.contact[0].any(), "sliding, not held"
    depth = ground.height_at(state.x) - state.y
    assert depth.max() <= 1e-9


@pytest.mark.parametrize("mu, v", [(0.3, 1.0), (0.6, 2.0), (1.0, 3.0)])
def test_a_block_sliding_on_flat_ground_stops_after_v_squared_over_two_mu_g(mu, v):
    body, ground, params, plan, state = world(flat_terrain(), friction=mu)
    state = run(state, plan, ground, params, 0.5)
    assert state.contact[0, :2].all()
    start = centre(state, body)
    state.contact[:] = False
    state.vel[0] = v
    for _ in range(round(2 * v / (mu * G) / params.dt)):     # twice the time it takes to stop
        state = step(state, plan, ground, params)
    assert state.contact[0, :2].all() and not state.vel[:, 0, :2].any(), "its base stopped, held"
    travel = centre(state, body)[0] - start[0]
    # Each step's error is about a step's travel at the start, v dt.
    assert travel == pytest.approx(v * v / (2 * mu * G), abs=2 * v * params.dt)


@pytest.mark.parametrize("friction", [math.inf, 1.0], ids=["infinite", "mu=1"])
def test_infinite_friction_holds_a_block_on_a_55_degree_slope_as_the_paper_does(friction):
    """tan 55° = 1.43: with μ = 1 the block slides; the paper's ground holds it."""
    body, ground, params, plan, state = world(slope(math.radians(55)), SLED, friction=friction)
    state = run(state, plan, ground, params, 0.5)
    settled = state.pos.copy()
    state = run(state, plan, ground, params, 2.0)
    moved = np.hypot(*(state.pos - settled)).max()
    assert (moved < 1e-3) == (friction == math.inf)
    assert PhysicsParams().friction == math.inf


@pytest.mark.parametrize("mu", [0.0, 0.2])
def test_points_sliding_fast_over_rough_ground_never_end_a_step_below_it(mu):
    """A slide goes on along the segment it hit; over a hollow that would take it under the next
    segment, and it is put back on the ground."""
    terrain = random_terrain(TerrainParams(bump_height=0.3, roughness=1.0), 5)
    model, _ = parse_model("point 0 0\npoint 0.5 0.1\nline 0 1\n")
    n = 30
    params = PhysicsParams(drag=0.0, friction=mu)
    body, ground = Body(model), TerrainBatch([terrain] * n)
    plan, state = StepPlan(body, n, params), initial_state(body, ground, params)
    state.pos[0] += 50.0
    state.pos[1] = terrain.height_at(state.x) + 0.05
    state.vel[0] = (np.linspace(2, 40, n) * np.where(np.arange(n) % 2, 1, -1))[:, None]
    slid = 0.0
    for _ in range(int(3 / params.dt)):
        before = state.x.copy()
        state = step(state, plan, ground, params)
        depth = terrain.height_at(state.x) - state.y
        assert depth.max() <= 1e-9, "a point ended a step below the ground"
        on_ground = depth > -1e-6
        slid = max(slid, float(np.abs(state.x - before)[on_ground].max(initial=0.0)))
    assert slid > 0.05, "points slid along the ground"


def test_friction_is_recorded_in_the_settings_and_an_old_file_without_it_is_infinite():
    sticky = EvolveSettings()
    assert sticky.physics.friction == math.inf
    text = json.dumps(sticky.to_dict())          # strict JSON: null for infinite
    assert '"friction": null' in text and "Infinity" not in text
    assert EvolveSettings.from_dict(json.loads(text)).physics.friction == math.inf
    old = sticky.to_dict()
    del old["physics"]["friction"]
    assert EvolveSettings.from_dict(old).physics.friction == math.inf
    finite = EvolveSettings.from_dict({**old, "physics": {**old["physics"], "friction": 0.6}})
    assert finite.physics.friction == 0.6
    assert EvolveSettings.from_dict(json.loads(json.dumps(finite.to_dict()))) == finite


@pytest.mark.parametrize("bad", [-0.5, "high", True, float("nan")])
def test_a_friction_that_is_not_a_number_at_least_zero_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="friction"):
        PhysicsParams.from_dict({"friction": bad})
    if isinstance(bad, float):
        with pytest.raises(ValueError, match="friction"):
            PhysicsParams(friction=bad).check()


def test_evolve_takes_friction_as_a_number_or_inf_and_refuses_a_negative_one_by_name():
    assert settings_from_flags(["--friction", "0.6"]).physics.friction == 0.6
    assert settings_from_flags(["--friction", "inf"]).physics.friction == math.inf
    assert settings_from_flags([]).physics.friction == math.inf
    with pytest.raises(SettingsError, match="friction -1"):
        settings_from_flags(["--friction", "-1"])


def test_a_point_stuck_on_the_bodys_own_line_does_not_slide_at_any_ground_friction():
    """Friction is the ground's: on frictionless ground (μ = 0) a dumbbell thrown sideways onto
    a bar of the body sticks where it lands (§3.3, as ever), and slides on where it lands on the
    ground instead."""
    bar = Model("bar", [[-1, 1], [1, 1], [-0.2, 1.6], [0.25, 1.5]], [[0, 1], [2, 3]],
                mass=[np.inf, np.inf, 1, 1])
    for self_collision in (True, False):
        params = PhysicsParams(drag=0.0, friction=0.0, self_collision=self_collision)
        body, ground = Body(bar), TerrainBatch([flat_terrain()])
        plan, state = StepPlan(body, 1, params), initial_state(body, ground, params)
        state.pos[:] = bar.points.T[:, None, :]
        state.vel[0, 0, 2:] = 0.5
        state = run(state, plan, ground, params, 1.5)
        landed = state.x[0, 2:].copy()
        state = run(state, plan, ground, params, 1.0)
        moved = state.x[0, 2:] - landed
        if self_collision:
            assert (state.contact_line[0, 2:] == 0).all() and np.abs(moved).max() < 1e-9
        else:
            assert state.y[0, 2:] == pytest.approx([0, 0], abs=1e-6)
            assert moved == pytest.approx([0.5, 0.5], rel=1e-3), "slides on at 0.5 m/s"

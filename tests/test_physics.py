"""Physics checked against physics nobody here wrote: free fall, a pendulum's period, momentum in free
flight, resting contact on a slope, and the ground holding at any speed."""

import math

import numpy as np
import pytest

from creeper_addon.model import Model, parse_model
from creeper_addon.physics import Body, PhysicsParams, StepPlan, initial_state, step
from creeper_addon.simulate import ControlParams, rollout
from creeper_addon.terrain import Terrain, TerrainBatch, TerrainParams, flat_terrain, random_terrain
from creeper_addon.controller import genome_length, network_for, random_genes

G = 9.81


def world(model, terrains, **params):
    params = PhysicsParams(**params)
    body = Body(model)
    ground = TerrainBatch(terrains)
    return body, ground, params, StepPlan(body, ground.n, params), initial_state(body, ground, params)


def line_lengths(state, body):
    d = state.pos[:, :, body.line_j] - state.pos[:, :, body.line_i]
    return np.hypot(d[0], d[1])


def test_free_fall_matches_the_closed_form_without_drag():
    model, _ = parse_model("point 0 0\npoint 1 0\nline 0 1\n")
    body, ground, params, plan, state = world(model, [flat_terrain()], drag=0.0)
    y0 = 1000.0
    state.pos[1] = y0
    n = 600
    for _ in range(n):
        state = step(state, plan, ground, params)
    t = n * params.dt
    expected = y0 - G * t * t / 2
    assert np.all(np.abs(state.y / expected - 1) < 1e-9)
    assert np.all(np.abs(state.vel[1] / (-G * t) - 1) < 1e-9)


def test_drag_slows_a_coasting_body_exponentially():
    """Linear drag a = -k v: v(t) = v0 e^(-k t), x(t) = x0 + v0 (1 - e^(-k t)) / k."""
    model, _ = parse_model("point 0 0\npoint 1 0\nline 0 1\n")
    k, v0 = 0.5, 3.0
    body, ground, params, plan, state = world(model, [flat_terrain()], drag=k, gravity=0.0)
    state.pos[1] = 10.0
    state.vel[0] = v0
    n = int(round(4.0 / params.dt))
    for _ in range(n):
        state = step(state, plan, ground, params)
    t = n * params.dt
    # The explicit step keeps (1 - k dt) per step: 0.3% off e^(-k t) after 4 s at k = 0.5.
    assert state.vel[0] == pytest.approx(v0 * math.exp(-k * t), rel=5e-3)
    assert state.x - model.points[:, 0] == pytest.approx(v0 * (1 - math.exp(-k * t)) / k,
                                                          rel=5e-3)


@pytest.mark.parametrize("strength", [100.0, 400.0])
def test_a_muscle_pulls_its_ends_together_no_harder_than_its_strength(strength):
    """Told to shrink by 40% at once, a muscle between two free 1 kg points accelerates them
    towards each other at exactly muscle_strength (m/s²), each end half of it."""
    model, _ = parse_model("point 0 0\npoint 1 0\nmuscle 0 1\n")
    body, ground, params, plan, state = world(model, [flat_terrain()], gravity=0.0, drag=0.0,
                                              muscle_strength=strength)
    state.pos[1] = 5.0
    state.target_length[:] = 0.6
    after = step(state, plan, ground, params)
    closing = after.vel[0, 0, 0] - after.vel[0, 0, 1]
    assert closing / params.dt == pytest.approx(strength, rel=1e-9)
    assert after.vel[0, 0, 0] == pytest.approx(-after.vel[0, 0, 1], rel=1e-12)


def test_pendulum_period_matches_two_pi_root_l_over_g():
    angle = math.radians(5)
    model, _ = parse_model(f"point 0 3 fixed\npoint {math.sin(angle)!r} {3 - math.cos(angle)!r} 1\n"
                           "line 0 1 1.0\n")
    body, ground, params, plan, state = world(model, [flat_terrain()], drag=0.0)
    # Drawn 2 m above the ground and held by its pivot, it starts where it is drawn.
    np.testing.assert_array_equal(state.pos.transpose(1, 2, 0)[0], model.points)
    xs = []
    for _ in range(int(20 / params.dt)):
        state = step(state, plan, ground, params)
        xs.append(state.x[0, 1])
    xs = np.array(xs)
    up = np.flatnonzero((xs[:-1] < 0) & (xs[1:] >= 0))
    crossings = (up + 1 + xs[up] / (xs[up] - xs[up + 1])) * params.dt
    period = np.diff(crossings).mean()
    assert len(crossings) >= 8
    assert period == pytest.approx(2 * math.pi * math.sqrt(1.0 / G), rel=0.01)
    assert state.x[0, 0] == 0 and state.y[0, 0] == 3


def spinning_square():
    model, _ = parse_model("point 0 0\npoint 1 0 2\npoint 1 1\npoint 0 1 0.5\n"
                           "line 0 1\nline 1 2\nline 2 3\nline 3 0\nline 0 2\nline 1 3\n")
    return model


def test_free_flight_conserves_momentum_and_keeps_lengths():
    model = spinning_square()
    body, ground, params, plan, state = world(model, [flat_terrain()], drag=0.0, gravity=0.0)
    state.pos[1] = model.points[:, 1] + 50
    centre = model.points.mean(axis=0)
    omega = 3.0
    r = model.points - centre
    state.vel[0] = -omega * r[:, 1] + 0.7
    state.vel[1] = omega * r[:, 0] + 0.2
    mass = model.mass
    p0 = (state.vel * mass).sum(axis=2)
    rest = model.rest_length
    worst = 0.0
    for _ in range(int(10 / params.dt)):
        state = step(state, plan, ground, params)
        worst = max(worst, float(np.max(np.abs(line_lengths(state, body) / rest - 1))))
    p1 = (state.vel * mass).sum(axis=2)
    assert np.all(np.abs(p1 - p0) <= 1e-9 * np.abs(p0).max())
    assert worst < 0.005
    assert not state.contact.any()


def test_rigid_triangle_rests_on_a_20_degree_slope():
    slope = math.tan(math.radians(20))
    terrain = Terrain([[-20, -20 * slope], [20, 20 * slope]])
    model, _ = parse_model("point 0 0\npoint 0.4 0\npoint 0.2 0.3\nline 0 1\nline 1 2\nline 2 0\n")
    body, ground, params, plan, state = world(model, [terrain])
    for _ in range(int(2 / params.dt)):
        state = step(state, plan, ground, params)
    assert state.contact[0].sum() >= 2
    settled = state.pos.copy()
    for _ in range(int(10 / params.dt)):
        state = step(state, plan, ground, params)
    moved = np.hypot(*(state.pos - settled)).max()
    assert moved < 1e-3


@pytest.mark.parametrize("terrain", [flat_terrain(),
                                     random_terrain(TerrainParams(bump_height=0.3, roughness=1.0), 5)],
                         ids=["flat", "rough"])
def test_dropped_from_500_m_never_ends_a_step_below_the_ground(terrain):
    model, _ = parse_model("point 0.3 0\npoint 0.8 0.2\npoint 0.5 0.6\nline 0 1\nline 1 2\nline 2 0\n")
    body, ground, params, plan, state = world(model, [terrain], drag=0.0)
    state.pos[1] += 500
    fastest = 0.0
    for _ in range(int(14 / params.dt)):
        state = step(state, plan, ground, params)
        fastest = max(fastest, float(np.abs(state.vel).max()))
        depth = terrain.height_at(state.x[0]) - state.y[0]
        assert depth.max() <= 1e-9, "a point ended a step below the ground"
    assert fastest > 95
    assert state.contact.sum() >= 2 and np.abs(state.vel).max() < 0.1, "it came to rest on the ground"


def random_body(rng, n_points):
    points = rng.uniform([-0.5, 0.2], [0.5, 1.2], size=(n_points, 2))
    lines = {(int(rng.integers(k)), k) for k in range(1, n_points)}
    while len(lines) < min(2 * n_points, n_points * (n_points - 1) // 2):
        i, j = sorted(rng.choice(n_points, 2, replace=False).tolist())
        lines.add((i, j))
    lines = sorted(lines)
    muscle = rng.random(len(lines)) < 0.4
    return Model("random", points, np.array(lines), mass=rng.uniform(0.2, 3, n_points),
                 muscle=muscle)


def test_random_bodies_with_random_muscle_targets_stay_finite():
    rng = np.random.default_rng(7)
    terrains = [random_terrain(TerrainParams(bump_height=0.2, roughness=0.8), k) for k in range(20)]
    for _ in range(10):
        model = random_body(rng, int(rng.integers(4, 15)))
        body, ground, params, plan, state = world(model, terrains)
        muscles = body.muscle_lines
        rest = body.rest_length[muscles]
        for _ in range(int(60 / params.dt)):
            target = state.target_length.copy()
            target[:, muscles] = rest * rng.uniform(0.6, 1.4, size=(20, len(muscles)))
            state.target_length = target
            state = step(state, plan, ground, params)
        assert np.all(np.isfinite(state.pos)) and np.all(np.isfinite(state.vel))


def biped():
    from creeper_addon.model import read_model
    from pathlib import Path
    return read_model(Path(__file__).parent.parent / "models" / "biped.txt")[0]


def test_same_inputs_give_bit_identical_trajectories_whatever_the_batch():
    model = biped()
    length = genome_length(2 * model.n_muscles + model.n_points, 6, model.n_muscles)
    genes = random_genes(np.random.default_rng(3), 1, length)
    terrain = random_terrain(TerrainParams(), 11)

    def run(n):
        return rollout(model, network_for(model, np.repeat(genes, n, axis=0), 6), [terrain] * n,
                       3.0, record_fps=30)

    alone, again, batch = run(1), run(1), run(100)
    assert np.array_equal(alone.frames, again.frames)
    assert np.array_equal(batch.frames, np.repeat(alone.frames, 100, axis=1))
    assert np.array_equal(batch.distance, np.repeat(alone.distance, 100))
    assert np.array_equal(batch.energy, np.repeat(alone.energy, 100))


def test_an_individual_that_blew_up_leaves_the_rest_of_the_batch_alone():
    """NaN positions (a blow-up the physics should never give, but evolution must survive) are
    scored 0 after the rollout; meanwhile the step goes on for everyone, the others unchanged."""
    model = biped()
    terrains = [random_terrain(TerrainParams(), 11), random_terrain(TerrainParams(), 12)]
    _, ground, params, plan, state = world(model, terrains)
    _, ground_alone, _, plan_alone, alone = world(model, terrains[:1])
    for k in range(400):
        if k == 100:
            state.motion[:, 1] = np.nan
        state = step(state, plan, ground, params)
        alone = step(alone, plan_alone, ground_alone, params)
    assert np.isnan(state.motion[:, 1]).all()
    assert np.array_equal(state.motion[:, :1], alone.motion)


def test_fixed_points_never_move():
    model, _ = parse_model("point 0 2 fixed\npoint 0.5 2\npoint 1 2\nline 0 1\nline 1 2\n")
    body, ground, params, plan, state = world(model, [flat_terrain()])
    state.pos[1] = 2.0
    for _ in range(240):
        state = step(state, plan, ground, params)
    assert state.x[0, 0] == 0 and state.y[0, 0] == 2
    assert state.y[0, 2] < 2


def test_muscle_targets_are_held_within_their_limits():
    model = biped()
    n = 4

    class Push:
        def forward(self, inputs, t):
            return np.ones((n, model.n_muscles)) * (1 if t < 2 else -1)

    control = ControlParams()
    result = rollout(model, Push(), [flat_terrain()] * n, 4.0, control=control)
    rest = model.rest_length[model.muscle]
    target = result.final.target_length[:, model.muscle]
    assert np.allclose(target, control.min_ratio * rest)


def bar_and_dumbbell(bar_mass):
    """A bar from (-1, 1) to (1, 1) and a dumbbell above it: two pieces, which validation would
    refuse for a creature but physics takes."""
    return Model("bar", [[-1, 1], [1, 1], [-0.2, 1.6], [0.25, 1.5]], [[0, 1], [2, 3]],
                 mass=[bar_mass, bar_mass, 1, 1])


def test_self_collision_holds_a_body_on_its_own_line():
    model = bar_and_dumbbell(np.inf)
    for self_collision, lands_on in ((True, 1.0), (False, 0.0)):
        body, ground, params, plan, state = world(model, [flat_terrain()],
                                                  self_collision=self_collision)
        state.pos[:] = model.points.T[:, None, :]
        lowest = np.inf
        for _ in range(int(3 / params.dt)):
            state = step(state, plan, ground, params)
            lowest = min(lowest, float(state.y[0, 2:].min()))
        assert state.y[0, 2:] == pytest.approx([lands_on, lands_on], abs=0.01)
        assert state.touch[0, 2:].all()
        if self_collision:
            assert lowest > 1 - 0.01 and (state.contact_line[0, 2:] == 0).all()


def test_self_collision_conserves_momentum():
    model = bar_and_dumbbell(3.0)
    body, ground, params, plan, state = world(model, [flat_terrain()], self_collision=True,
                                              gravity=0.0, drag=0.0)
    state.pos[:] = model.points.T[:, None, :] + np.array([0, 20])[:, None, None]
    state.vel[1, 0, 2:] = -4.0
    state.vel[0, 0, 2:] = 0.5
    p0 = (state.vel * model.mass).sum(axis=2)

    def kinetic(s):
        return float(0.5 * (s.vel ** 2 * model.mass).sum())

    energy0 = kinetic(state)
    touched = False
    for _ in range(int(1 / params.dt)):
        state = step(state, plan, ground, params)
        touched |= bool(state.touch[0, 2:].any())
        assert np.allclose((state.vel * model.mass).sum(axis=2), p0, rtol=0, atol=1e-9)
    assert touched, "the dumbbell hit the bar"
    a, b = state.pos[:, 0, 0], state.pos[:, 0, 1]
    e = (b - a) / np.hypot(*(b - a))
    height = [e[0] * (state.y[0, k] - a[1]) - e[1] * (state.x[0, k] - a[0]) for k in (2, 3)]
    assert min(height) > -0.01, "and did not pass through it"
    assert kinetic(state) < 0.9 * energy0, "an inelastic collision loses energy"


def test_tilt_is_the_rotation_from_the_drawn_pose():
    from creeper_addon.simulate import tilt
    model = biped()
    body, ground, params, plan, state = world(model, [flat_terrain()] * 3)
    mass = body.mass
    centre = (mass[:, None] * model.points).sum(axis=0) / mass.sum()
    drawn = model.points - centre
    for k, degrees in enumerate((0.0, 35.0, -120.0)):
        a = math.radians(degrees)
        turned = drawn @ np.array([[math.cos(a), math.sin(a)], [-math.sin(a), math.cos(a)]])
        state.pos[0, k] = turned[:, 0] + 7.0
        state.pos[1, k] = turned[:, 1] + 3.0
    assert np.allclose(np.degrees(tilt(state, mass, drawn)), [0.0, 35.0, -120.0], atol=1e-9)


def test_a_toppling_body_has_fallen_and_is_credited_the_share_it_stayed_up():
    # A tall triangle on a 10 cm base with its centre of mass beyond the base: it topples.
    model, _ = parse_model("point 0 0\npoint 0.1 0\npoint 0.5 1.5\nline 0 1\nline 1 2\nline 2 0\n")
    standing, _ = parse_model("point 0 0\npoint 1 0\npoint 0.5 0.3\nline 0 1\nline 1 2\nline 2 0\n")
    short, long = (rollout(model, None, [flat_terrain()], seconds, fall_angle=60.0)
                   for seconds in (6.0, 12.0))
    assert short.fell[0] and long.fell[0]
    moved = Body(model).centre_of_mass_x(short.final.x)[0] - model.points[:, 0].mean()
    assert 0 < short.distance[0] < moved
    # The same fall at the same moment is worth half as much in a trial twice as long.
    assert long.distance[0] == pytest.approx(short.distance[0] / 2, rel=1e-12)
    assert not rollout(standing, None, [flat_terrain()], 6.0, fall_angle=60.0).fell[0]
    assert rollout(model, None, [flat_terrain()], 6.0).fell is None


def test_a_body_that_sinks_onto_its_belly_has_fallen_though_it_never_turns():
    from creeper_addon.simulate import upper_points
    table = ("point 0 0\npoint 1 0\npoint 0 0.3\npoint 1 0.3\nline 0 1\nline 2 3\n"
             "line 0 2 {r}\nline 1 3 {r}\nline 0 3 {r}\nline 1 2 {r}\n")
    sagging, _ = parse_model(table.format(r=0.001))
    stiff, _ = parse_model(table.format(r=0.5))
    assert list(upper_points(sagging)) == [2, 3]
    sank = rollout(sagging, None, [flat_terrain()], 6.0, fall_angle=60.0)
    assert sank.final.contact[0, 2:].all(), "the board lies on the ground"
    assert abs(sank.final.y[0, 2] - sank.final.y[0, 3]) < 1e-6, "level, never turned"
    assert sank.fell[0]
    assert not rollout(stiff, None, [flat_terrain()], 6.0, fall_angle=60.0).fell[0]


def test_the_body_of_the_bundled_creatures_is_their_upper_half():
    from creeper_addon.simulate import upper_points
    from creeper_addon.model import read_model
    from pathlib import Path
    quadruped = read_model(Path(__file__).parent.parent / "models" / "quadruped.txt")[0]
    assert list(upper_points(quadruped)) == [0, 1, 2, 3, 4]    # hips, back and head, not knees
    assert list(upper_points(biped())) == [0, 1, 2, 3, 5]      # hip, body and knees, not feet


def test_a_point_thrown_at_50_to_300_m_s_along_rough_ground_never_ends_a_step_below_it():
    """Faster than the broad phase's reach per step (45 m/s sideways at the default step), a
    point can pass every segment scanned from its start: it must still land on the ground."""
    terrain = random_terrain(TerrainParams(bump_height=0.3, roughness=1.0), 5)
    model, _ = parse_model("point 0 0\npoint 0.5 0.1\nline 0 1\n")
    n = 40
    body, ground, params, plan, state = world(model, [terrain] * n, drag=0.0)
    state.pos[0] += 200.0
    state.pos[1] = terrain.height_at(state.x) + 0.3
    speed = np.linspace(50, 300, n) * np.where(np.arange(n) % 2, 1, -1)   # both ways
    assert np.all(np.abs(speed) * params.dt > ground.reach)
    state.vel[0] = speed[:, None]
    state.vel[1] = -np.random.default_rng(1).uniform(5, 40, n)[:, None]
    landed = np.zeros_like(state.contact)
    for _ in range(60):
        state = step(state, plan, ground, params)
        depth = terrain.height_at(state.x) - state.y
        assert depth.max() <= 1e-9, "a point ended a step below the ground"
        landed |= state.contact
    # Not all still held: a stick that lands squeezed or stretched across two slopes pushes or
    # pulls its ends, and the net force lets some of them go again (§3.3).
    assert landed.all(), "every point landed and was held on the ground"


def test_points_skimming_at_5_to_44_m_s_just_above_rough_ground_never_end_a_step_below_it():
    """Slower than the broad phase's reach per step, a point is tested only against the ground
    near where its step starts: that must include a slope rising just beyond its cell."""
    terrain = random_terrain(TerrainParams(bump_height=0.3, roughness=1.0), 5)
    model, _ = parse_model("point 0 0\npoint 0.5 0\nline 0 1\n")
    n = 200
    rng = np.random.default_rng(2)
    body, ground, params, plan, state = world(model, [terrain] * n, drag=0.0)
    state.pos[0] += rng.uniform(5, 100, n)[:, None]          # where the random ground is rough
    state.pos[1] = terrain.height_at(state.x) + rng.uniform(0.001, 0.2, n)[:, None]
    speed = rng.uniform(5, 44, n) * rng.choice([-1, 1], n)
    assert np.all(np.abs(speed) * params.dt < ground.reach)
    state.vel[0] = speed[:, None]
    for _ in range(90):
        state = step(state, plan, ground, params)
        depth = terrain.height_at(state.x) - state.y
        assert depth.max() <= 1e-9, "a point ended a step below the ground"
    assert state.contact.mean() > 0.5, "most of them ran into the ground and are held on it"


@pytest.mark.parametrize("fps", [24, 25])
def test_recorded_frames_between_steps_blend_the_two_steps_around_them(fps):
    """At 24 or 25 fps frames fall between the 1/180 s steps: a frame at time t is the linear
    blend of the steps at s dt <= t <= (s + 1) dt. Checked against states stepped here, while
    a biped with muscles at their drawn lengths falls onto flat ground and folds."""
    model = biped()
    seconds = 1.0
    recorded = rollout(model, None, [flat_terrain()], seconds, record_fps=fps).frames[:, 0]
    body, ground, params, plan, state = world(model, [flat_terrain()])
    states = [state.pos[:, 0].T.copy()]
    for _ in range(int(round(seconds / params.dt))):
        state = step(state, plan, ground, params)
        states.append(state.pos[:, 0].T.copy())
    assert len(recorded) == seconds * fps + 1
    between = 0
    for k, frame in enumerate(recorded):
        s, w = divmod(k / fps / params.dt, 1.0)
        s = int(s)
        if w > 1 - 1e-6:
            s, w = s + 1, 0.0
        expected = states[s] if w == 0 else (1 - w) * states[s] + w * states[s + 1]
        assert frame == pytest.approx(expected, abs=1e-9), k
        if w > 0.1 and np.abs(states[s + 1] - states[s]).max() > 1e-4:
            between += 1
    assert between >= seconds * fps / 3, "many frames fall between two steps that differ"


@pytest.mark.parametrize("pushed_into_the_slope", [True, False], ids=["pushed", "pulled"])
def test_a_point_held_on_a_40_degree_slope_lets_go_when_pulled_off_along_the_normal(
        pushed_into_the_slope):
    """§3.3: a held point lets go when the force on it (lines and gravity) pulls it away from the
    ground, along the ground's normal n, not merely upwards. On a 40° slope a line pushing the
    point up and into the slope (at 30°, three times its weight) lifts it, but it stays; a line
    pulling it straight off along n with a force equal to its weight leaves the weight's downward
    pull stronger, but the point lets go."""
    angle = math.radians(40)
    terrain = Terrain([[-20, -20 * math.tan(angle)], [20, 20 * math.tan(angle)]])
    normal = np.array([-math.sin(angle), math.cos(angle)])
    if pushed_into_the_slope:
        up_and_in = math.radians(30)
        direction, times_weight = np.array([math.cos(up_and_in), math.sin(up_and_in)]), 3.0
        assert direction @ normal < 0 and direction[1] * times_weight > 1
    else:
        direction, times_weight = normal, 1.0
        assert normal[1] * times_weight < 1
    # Point 0 (1 kg) held at the origin; point 1 (1 kg, free) half a metre from it, behind it for
    # a push, along the direction for a pull, always above the ground.
    far_end = -0.5 * direction if pushed_into_the_slope else 0.5 * direction
    model = Model("stick", [[0, 0], far_end.tolist()], [[0, 1]], rigidity=[0.5])
    body, ground, params, plan, state = world(model, [terrain])
    state.pos[:, 0] = model.points.T
    assert terrain.height_at(far_end[0]) < far_end[1]
    state.contact[0, 0] = True
    state.contact_normal[:, 0, 0] = normal
    # Eq. 3 with the held end unmoved: the free end of mass m gets r δ / dt² along the line, so
    # the held end r m δ / dt² the other way. δ > 0 stretches the line (a pull), < 0 a push.
    force = times_weight * G
    delta = force * params.dt ** 2 / 0.5
    state.target_length[:] = 0.5 - delta if not pushed_into_the_slope else 0.5 + delta
    after = step(state, plan, ground, params)
    assert after.contact[0, 0] == pushed_into_the_slope
    assert after.touch[0, 0] == pushed_into_the_slope
    if pushed_into_the_slope:
        for _ in range(20):
            after = step(after, plan, ground, params)
            assert after.contact[0, 0] and (after.x[0, 0], after.y[0, 0]) == (0, 0), \
                "held where it touched"


def test_a_line_spinning_faster_than_the_turn_limit_is_braked_to_it_keeping_momentum():
    """The explicit step cannot follow a line that turns more than MAX_TURN_PER_STEP radians in
    one step: a line whose ends' relative speed exceeds that rate times its length is brought back
    to it in one step, by equal and opposite impulses on its ends, so momentum is unchanged; and
    it never spins faster again."""
    from creeper_addon.physics import MAX_TURN_PER_STEP
    model = Model("stick", [[0, 0], [1, 0]], [[0, 1]], mass=[1.0, 3.0])
    body, ground, params, plan, state = world(model, [flat_terrain()], gravity=0.0, drag=0.0)
    limit = MAX_TURN_PER_STEP / params.dt                                  # rad/s
    omega = 1.6 * limit
    mass = model.mass
    centre = (model.points * mass[:, None]).sum(axis=0) / mass.sum()
    state.pos[1] += 50
    r = model.points - centre
    state.vel[0] = -omega * r[:, 1] + 2.0
    state.vel[1] = omega * r[:, 0] - 1.0
    p0 = (state.vel * mass).sum(axis=2)

    def length_and_spin(s):
        """The line's length (m) and its ends' relative speed (m/s)."""
        return (np.hypot(*(s.pos[:, 0, 1] - s.pos[:, 0, 0])),
                np.hypot(*(s.vel[:, 0, 1] - s.vel[:, 0, 0])))

    assert length_and_spin(state) == pytest.approx((1.0, omega))
    for k in range(20):
        length, _ = length_and_spin(state)
        state = step(state, plan, ground, params)
        _, spin = length_and_spin(state)
        if k == 0:
            assert spin == pytest.approx(limit * length, rel=1e-9), "braked to the limit"
        assert spin <= limit * length * (1 + 1e-9), k
        assert np.abs((state.vel * mass).sum(axis=2) - p0).max() <= 1e-12 * np.abs(p0).max()

"""The network controller (paper §4.2, eqs. 5-13) and the genome file."""

import json
from pathlib import Path
import math

import numpy as np
import pytest

from creeper_addon import controller
from creeper_addon.codes import CODE_MAX, decode, encode
from creeper_addon.controller import CLOCK_SCALE, Network, genome_length, random_genes
from creeper_addon.genome import GenomeError, genome_from_dict, load_genome, make_genome, save_genome
from creeper_addon.model import parse_model
from creeper_addon.physics import PhysicsParams

# Corners of a parameter's gene space: both ends and the two codes next to 0.
CORNERS = [0, 1, 32767, 32768, CODE_MAX - 1, CODE_MAX]
INPUTS = [-1e6, -3.0, -1.0, -1e-9, 0.0, 1e-9, 0.5, 1.0, 3.0, 1e6]

EQ9, EQ10, EQ11, EQ12, EQ13 = range(5)


def kind_code(kind):
    """The middle code of the gene range that chooses transfer function `kind`."""
    return int((kind + 0.5) * 65536 / 5)


def single_neuron_genes(kind, theta, a, s, f, weight=CODE_MAX):
    """Genes of a 1-input, 1-hidden, 1-output network whose output neuron passes the hidden value
    through eq. 9 with a = 1/2 and s ~ 0 (x + 1.5e-5), so the output shows the hidden neuron."""
    hidden = [weight, kind_code(kind), theta, a, s, f]
    output = [CODE_MAX, kind_code(EQ9), 0, int(encode(0.5)), 32768, 0]
    return np.array([hidden + output], dtype=np.uint16)


def paper_function(kind, x, theta, a, s, f, t):
    """Eqs. 9-13 written straight from the paper (valid where they are finite)."""
    if kind == EQ9:
        return 2 * x * a + s
    if kind == EQ10:
        return 1.0 - (theta + 1) ** (2 * x * (a + 1))
    if kind == EQ11:
        return 1.0 if x > s + theta else (-1.0 if x < s - theta else 0.0)
    if kind == EQ12:
        return 2 * a / (1 + 2 ** (-(6 + 3 * theta) * (x + s))) - a
    return a * math.cos(0.63 * t * f * CLOCK_SCALE + s * math.pi) + theta


def through_output(h):
    """What the output neuron of single_neuron_genes makes of hidden value h."""
    return float(np.clip(2 * h * decode(encode(0.5)) + decode(32768), -1, 1))


def test_genome_length_and_shape_checks():
    assert genome_length(10, 8, 3) == 8 * (10 + 5) + 3 * (8 + 5)
    model = parse_model("point 0 0\npoint 1 0\npoint 0 1\nline 0 1\nmuscle 1 2\nmuscle 0 2\n")[0]
    assert controller.n_inputs(model) == 2 * 2 + 3
    net = controller.network_for(model, np.zeros((4, genome_length(7, 8, 2)), np.uint16))
    assert net.forward(np.zeros((4, 7)), 0.0).shape == (4, 2)
    with pytest.raises(ValueError, match="needs 122 genes"):
        Network(np.zeros((4, 131), np.uint16), 7, 8, 2)
    with pytest.raises(ValueError, match="inputs of shape"):
        net.forward(np.zeros((3, 7)), 0.0)


@pytest.mark.parametrize("kind", range(5))
def test_each_transfer_function_matches_the_paper(kind):
    rng = np.random.default_rng(kind)
    for _ in range(200):
        theta, a, s, f = (int(c) for c in rng.integers(0, CODE_MAX + 1, 4))
        # Eq. 10 with a base near 0 and eq. 11 with θ < 0 are edge cases tested below.
        if kind == EQ10 and decode(theta) < -0.9 or kind == EQ11 and decode(theta) < 0:
            continue
        x = float(rng.uniform(-1, 1))
        t = float(rng.uniform(0, 30))
        net = Network(single_neuron_genes(kind, theta, a, s, f), 1, 1, 1)
        got = net.forward(np.array([[x]]), t)[0, 0]
        want = through_output(np.clip(paper_function(kind, x, *decode([theta, a, s, f]), t),
                                      -1, 1))
        assert got == pytest.approx(want, abs=1e-12)


@pytest.mark.parametrize("kind", range(5))
def test_every_function_is_finite_at_the_corners_of_its_gene_space(kind):
    genes = np.array([single_neuron_genes(kind, th, a, s, f, w)[0]
                      for th in CORNERS for a in CORNERS for s in CORNERS
                      for f in (0, CODE_MAX) for w in (0, CODE_MAX)], dtype=np.uint16)
    net = Network(genes, 1, 1, 1)
    with np.errstate(all="raise"):
        for x in INPUTS:
            for t in (0.0, 1.7, 30.0, 1e5):
                out = net.forward(np.full((len(genes), 1), x), t)
                assert np.all(np.isfinite(out)) and np.all(np.abs(out) <= 1.0)


def test_eq10_with_a_zero_base_is_the_limit_not_infinity():
    zero_base = 0                       # θ = -1: the base θ + 1 is 0
    a = CODE_MAX                        # a = 1: exponent 2x(a+1) = 4x
    net = Network(single_neuron_genes(EQ10, zero_base, a, 32768, 0), 1, 1, 1)
    # 0^(positive) = 0, so f = 1; 0^(negative) = +inf, so f -> -inf, clipped by eq. 6 to -1.
    assert net.forward(np.array([[0.5]]), 0.0)[0, 0] == pytest.approx(through_output(1.0))
    assert net.forward(np.array([[-0.5]]), 0.0)[0, 0] == pytest.approx(through_output(-1.0))


def test_eq11_with_negative_theta_is_a_step_at_s_plus_theta():
    theta, s = int(encode(-0.4)), int(encode(0.2))
    edge = decode(s) + decode(theta)                 # -0.2
    net = Network(single_neuron_genes(EQ11, theta, 0, s, 0), 1, 1, 1)
    below, above = net.forward(np.array([[edge - 0.01]]), 0)[0, 0], \
        net.forward(np.array([[edge + 0.01]]), 0)[0, 0]
    assert below == pytest.approx(through_output(-1.0))
    assert above == pytest.approx(through_output(1.0))
    # With θ > 0 there is a dead band of half-width θ around s that gives 0.
    net = Network(single_neuron_genes(EQ11, int(encode(0.4)), 0, s, 0), 1, 1, 1)
    assert net.forward(np.array([[0.2]]), 0)[0, 0] == pytest.approx(through_output(0.0))


def test_eq13_is_a_clock_of_simulated_time():
    f = int(encode(0.5))
    net = Network(single_neuron_genes(EQ13, int(encode(0.0)), int(encode(0.5)), 32768, f), 1, 1, 1)
    period = 2 * math.pi / (0.63 * CLOCK_SCALE * decode(f))
    ts = np.linspace(0, 3 * period, 40)
    out = np.array([net.forward(np.array([[0.3]]), t)[0, 0] for t in ts])
    shifted = np.array([net.forward(np.array([[-0.9]]), t + period)[0, 0] for t in ts])
    assert np.ptp(out) > 0.4                          # it oscillates...
    assert np.allclose(out, shifted, atol=1e-9)       # ...with its period, whatever the input


def test_weighted_sum_is_scaled_by_the_sum_of_weight_magnitudes():
    # Hidden neuron: eq. 9 with a = 1/2, s ~ 0, i.e. h ~ u = Σ w x / Σ|w|.
    w = np.array([int(encode(0.75)), int(encode(-0.25)), int(encode(0.5))])
    hidden = [*w, kind_code(EQ9), 0, int(encode(0.5)), 32768, 0]
    output = [CODE_MAX, kind_code(EQ9), 0, int(encode(0.5)), 32768, 0]
    net = Network(np.array([hidden + output], np.uint16), 3, 1, 1)
    x = np.array([[0.4, -0.8, 0.2]])
    wv = decode(w)
    u = float(x[0] @ wv / np.abs(wv).sum())
    a, s = decode(encode(0.5)), decode(32768)
    assert net.forward(x, 0.0)[0, 0] == pytest.approx(2 * (2 * u * a + s) * a + s, abs=1e-12)


def test_a_batch_equals_its_rows_bit_for_bit():
    rng = np.random.default_rng(11)
    n_in, n_hidden, n_out = 17, 8, 5
    genes = random_genes(rng, 40, genome_length(n_in, n_hidden, n_out))
    x = rng.normal(size=(40, n_in))
    batch = Network(genes, n_in, n_hidden, n_out).forward(x, 2.5)
    for k in (0, 13, 39):
        alone = Network(genes[k:k + 1], n_in, n_hidden, n_out).forward(x[k:k + 1], 2.5)
        assert np.array_equal(alone[0], batch[k])
    assert np.all(np.abs(batch) <= 1) and len(np.unique(batch.round(6))) > 50


def test_random_networks_use_all_five_functions_evenly():
    codes = np.arange(CODE_MAX + 1)
    counts = np.bincount(controller.function_choice(codes), minlength=5)
    assert counts.min() >= 13107 and counts.max() <= 13108 and counts.sum() == 65536


# --- the genome file -------------------------------------------------------------------------

BIPED = """name stick
point 0 1
point -0.3 0
point 0.3 0
point 0 1.6
line 0 3
muscle 0 1
muscle 0 2
line 1 2
"""


@pytest.fixture
def stick():
    return parse_model(BIPED, "stick.txt")[0]


def stick_genome(model, seed=0):
    length = genome_length(controller.n_inputs(model), 6, controller.n_outputs(model))
    genes = random_genes(np.random.default_rng(seed), 1, length)[0]
    return make_genome(model, genes, hidden=6, fitness=1.25, generation=7,
                       settings={"seconds": 12.0, "energy_weight": 0.01})


def test_genome_file_round_trips_and_drives_a_batch(stick, tmp_path):
    genome = stick_genome(stick)
    path = tmp_path / "best.json"
    save_genome(genome, path)
    d = json.loads(path.read_text())
    assert d["format"] == "creeper-genome" and d["version"] == 3
    assert d["model"]["name"] == "stick" and d["model"]["muscles"] == 2
    back = load_genome(path, stick)
    assert back.to_dict() == genome.to_dict() and back.warnings == []
    assert (back.settings["seconds"], back.energy_weight, back.generation, back.fitness) == (
        12.0, 0.01, 7, 1.25)
    net = back.controller(n=3)
    x = np.random.default_rng(1).normal(size=(3, controller.n_inputs(stick)))
    x[:] = x[0]
    out = net.forward(x, 1.0)
    assert out.shape == (3, 2) and np.array_equal(out[0], out[2])


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(format="something-else"), "not a Creeper genome"),
    (lambda d: d.update(version=99), "version 99 is not supported"),
    (lambda d: d["genes"].pop(), "but a network of 6 hidden neurons for its model's 4 points "
                                 "and 2 muscles needs"),
    (lambda d: d["model"].update(points=99), "for its model's 99 points and 2 muscles needs 670"),
    (lambda d: d["genes"].__setitem__(3, 70000), "gene 3 is 70000"),
    (lambda d: d["genes"].__setitem__(0, -1), "gene 0 is -1"),
    (lambda d: d["genes"].__setitem__(5, 1.5), "gene 5 is 1.5"),
    (lambda d: d["genes"].__setitem__(2, True), "gene 2 is True"),
    (lambda d: d["genes"].__setitem__(4, 1 << 70), "gene 4 is 1180591620717411303424"),
    (lambda d: d.update(fitness=10 ** 400), "\"fitness\" must be a number"),
    (lambda d: d["settings"].update(physics={"dt": 10 ** 400}),
     r"settings\.physics: dt must be a number"),
    (lambda d: d.update(hidden=0), "\"hidden\" must be"),
    (lambda d: d.update(fitness="fast"), "\"fitness\" must be a number"),
    (lambda d: d.pop("model"), "\"model\" must be an object"),
    (lambda d: d["settings"].update(physics={"dt": "x"}), r"settings\.physics: dt must be a number"),
    (lambda d: d["settings"].update(physics=5), r"settings\.physics: must be an object"),
    (lambda d: d["settings"].update(physics={"self_collision": "false"}),
     "self_collision must be true or false"),
    (lambda d: d["settings"].update(elites=2.5), "settings: elites must be a whole number"),
    (lambda d: d["settings"].update(physics={"clearance": -0.5}), r"clearance -0\.5 must be in"),
    (lambda d: d["settings"].update(control={"rate_hz": 0}), r"control rate 0(\.0)? Hz"),
    (lambda d: d["settings"].update(control={"max_delta": 1e300}), "max_delta"),
    (lambda d: d["settings"].update(control={"max_ratio": 1.0}),
     "muscle limits need 0 < min_ratio <= 1 < max_ratio, not 0.6 and 1"),
    (lambda d: d["settings"].update(terrain={"roughness": float("nan")}), "roughness must be"),
    (lambda d: d["settings"].update(energy_weight="heavy"),
     "settings: energy_weight must be a number"),
    (lambda d: d["settings"].update(seconds=-1), "settings: seconds must be a number"),
])
def test_bad_genome_objects_say_what_is_wrong(stick, edit, message):
    d = stick_genome(stick).to_dict()
    edit(d)
    with pytest.raises(GenomeError, match=message):
        genome_from_dict(d, stick)


def test_a_genome_from_an_older_version_loads_without_its_retired_setting(stick):
    """Files written before the terrain scan sized itself carry physics.terrain_segments."""
    d = stick_genome(stick).to_dict()
    d["settings"]["physics"] = {"dt": 1 / 240, "terrain_segments": 3}
    assert genome_from_dict(d, stick).physics == PhysicsParams(dt=1 / 240)


def test_truncated_or_foreign_files_give_clear_messages(stick, tmp_path):
    path = tmp_path / "g.json"
    text = json.dumps(stick_genome(stick).to_dict())
    path.write_text(text[: len(text) // 2])
    with pytest.raises(GenomeError, match="g.json:1: not a valid genome file"):
        load_genome(path, stick)
    path.write_text('{"points": [[0, 0], [1, 0]]}')
    with pytest.raises(GenomeError, match="g.json: not a Creeper genome"):
        load_genome(path, stick)
    with pytest.raises(GenomeError, match="cannot read genome"):
        load_genome(tmp_path / "missing.json", stick)


def test_a_genome_for_another_model_says_so(stick):
    genome = stick_genome(stick).to_dict()
    other = parse_model(BIPED.replace("name stick", "name crab") + "point 0.5 1\nmuscle 4 0\n")[0]
    with pytest.raises(GenomeError, match=r"evolved for model 'stick' \(4 points, 4 lines, "
                                          r"2 muscles\), not for 'crab' \(5 points, 5 lines, "
                                          r"3 muscles\)"):
        genome_from_dict(genome, other)
    moved = parse_model(BIPED.replace("point 0 1.6", "point 0.1 1.6"))[0]
    replay = genome_from_dict(genome, moved)
    assert len(replay.warnings) == 1 and "differs in shape" in replay.warnings[0]


def test_weighted_sums_are_added_in_input_order_whatever_the_batch():
    from creeper_addon.controller import sum_in_order
    rng = np.random.default_rng(5)
    for shape in [(9, 1, 1), (16, 1, 1), (23, 8, 100), (8, 1, 2), (40, 3, 1)]:
        terms = rng.standard_normal(shape) * 10.0 ** rng.uniform(-6, 6, shape)
        in_order = np.zeros(shape[1:])
        for term in terms:
            in_order = in_order + term
        assert np.array_equal(sum_in_order(terms), in_order)


# --- what the network reads --------------------------------------------------------------------

def test_the_network_reads_filtered_lengths_their_change_and_the_touch_sensors():
    """§4.2's inputs, as ControlParams documents them, checked against the states of a run
    stepped here: per muscle (filtered length / drawn length - 1) / (max_ratio - 1) and (change
    of the filtered length) / (max_delta × drawn length), where each control step the filtered
    length takes length_filter of the way to the measured one; then a touch sensor per point."""
    from creeper_addon.model import read_model
    from creeper_addon.physics import Body, StepPlan, initial_state, step
    from creeper_addon.simulate import ControlParams, rollout
    from creeper_addon.terrain import TerrainBatch, flat_terrain

    model = read_model(Path(__file__).parent.parent / "models" / "biped.txt")[0]
    m = model.n_muscles

    class Recording:
        """Reads the inputs and keeps every muscle at its drawn length."""
        def __init__(self):
            self.inputs, self.times = [], []

        def forward(self, inputs, t):
            self.inputs.append(np.array(inputs[0]))
            self.times.append(t)
            return np.zeros((1, m))

    physics, control = PhysicsParams(), ControlParams(length_filter=0.3)
    seconds = 0.5
    recording = Recording()
    rollout(model, recording, [flat_terrain()], seconds, physics, control)

    body, ground = Body(model), TerrainBatch([flat_terrain()])
    plan, state = StepPlan(body, 1, physics), initial_state(body, ground, physics)
    every = round(1 / (control.rate_hz * physics.dt))
    i, j = model.lines[model.muscle].T
    rest = model.rest_length[model.muscle]

    def measured(s):
        return np.hypot(s.x[0, j] - s.x[0, i], s.y[0, j] - s.y[0, i])

    filtered, expected = measured(state), []
    for k in range(int(round(seconds / physics.dt))):
        if k % every == 0:
            new = filtered + control.length_filter * (measured(state) - filtered)
            expected.append((k * physics.dt, (new / rest - 1) / (control.max_ratio - 1),
                             (new - filtered) / (control.max_delta * rest), state.touch[0]))
            filtered = new
        state = step(state, plan, ground, physics)

    assert len(recording.inputs) == len(expected) == 10
    for x, t, (when, length, change, touch) in zip(recording.inputs, recording.times, expected):
        assert t == pytest.approx(when, abs=1e-12)
        assert x[:m] == pytest.approx(length, abs=1e-12)
        assert x[m:2 * m] == pytest.approx(change, abs=1e-12)
        assert np.array_equal(x[2 * m:], touch.astype(np.float64))
    # It fell the drawn millimetre and stands: its feet (4, 6) touch, the hip not; the legs
    # flex as it settles, so lengths and their changes are not all 0.
    assert list(np.flatnonzero(recording.inputs[1][2 * m:])) == [4, 6]
    assert all(x[2 * m] == 0 for x in recording.inputs)
    assert np.abs(np.array(recording.inputs)[1:, m:2 * m]).max() > 0.05

"""Symmetric controllers (paper §7): pairs of limbs in the model text format, and a paired genome
expanded into an ordinary network whose second muscle of a pair is driven half a clock period
after its first."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from creeper_addon import backend
from creeper_addon.codes import decode
from creeper_addon.controller import (CLOCK_SCALE, Network, genome_length, genome_length_for,
                                      network_for, random_genes)
from creeper_addon.genome import GenomeError, genome_from_dict, load_genome, make_genome, save_genome
from creeper_addon.model import ModelError, format_model, parse_model, read_model
from creeper_addon.model_check import pairs_from_ids
from creeper_addon.simulate import ControlParams
from creeper_addon.terrain import TerrainParams, random_terrain

MODELS = Path(__file__).parent.parent / "models"
CLOCK_CODE = int(4.5 * 65536 / 5)       # chooses eq. 13
LINEAR_CODE = int(0.5 * 65536 / 5)      # chooses eq. 9


def paired_quadruped():
    """The bundled quadruped with its left and right legs paired (lines 10-14, 11-15, 18-22,
    19-23: knee and foot muscles of the rear, then the front legs)."""
    text = (MODELS / "quadruped.txt").read_text()
    return parse_model(text + "pair 10 14\npair 15 11\npair 18 22\npair 19 23\n", "q.txt")[0]


def test_pairs_read_as_line_indices_and_number_the_muscles():
    model = paired_quadruped()
    # Each pair's lower line first, whatever order it was written in.
    assert model.pairs.tolist() == [[10, 14], [11, 15], [18, 22], [19, 23]]
    assert model.muscle_pairs == [(0, 2), (1, 3), (4, 6), (5, 7)]
    assert "4 pairs" in model.summary()


def test_a_paired_model_round_trips_through_text():
    model = paired_quadruped()
    text = format_model(model)
    assert text.endswith("pair 10 14\npair 11 15\npair 18 22\npair 19 23\n")
    again, warnings = parse_model(text, "again.txt")
    assert again == model and warnings == []
    unpaired = read_model(MODELS / "quadruped.txt")[0]
    assert unpaired != model and "pair" not in format_model(unpaired)


TWO_MUSCLES = "point 0 0\npoint 1 0\npoint 0 1\npoint 1 1\nmuscle 0 1\nmuscle 2 3\nline 0 2\n"
PAIR_ERRORS = [
    (TWO_MUSCLES + "pair 0 2\n", 8, "pair 0 2: line 2 is not a muscle; only muscles are pairs"),
    (TWO_MUSCLES + "pair 0 5\n", 8, "pair 0 5 refers to line 5, but the lines are numbered 0 to 2"),
    (TWO_MUSCLES + "pair 1 1\n", 8, "pair 1 1 pairs line 1 with itself"),
    (TWO_MUSCLES + "muscle 1 3\npair 0 1\npair 1 3\n", 10, "line 1 is in two pairs"),
    (TWO_MUSCLES + "pair 0\n", 8, "pair takes 2 values, got 1: expected 'pair <k> <l>'"),
    (TWO_MUSCLES + "pair 0 1 2\n", 8, "pair takes 2 values, got 3"),
    (TWO_MUSCLES + "pair 0 left\n", 8, "line index 'left' is not a whole number"),
]


@pytest.mark.parametrize("text,lineno,message", PAIR_ERRORS)
def test_bad_pairs_are_refused_naming_file_and_line(text, lineno, message):
    with pytest.raises(ModelError) as e:
        parse_model(text, "legs.txt")
    assert str(e.value).startswith(f"legs.txt:{lineno}: {message}")


def test_pair_ids_must_each_be_on_exactly_two_lines():
    assert pairs_from_ids([0, 3, 0, 7, 3, 7]).tolist() == [[1, 4], [3, 5]]
    assert pairs_from_ids([0, 0]).shape == (0, 2)
    for ids, lines in (([0, 5, 0], [1]), ([2, 2, 2, 0], [0, 1, 2])):
        with pytest.raises(ModelError) as e:
            pairs_from_ids(ids)
        assert e.value.lines == tuple(lines)
        assert f"on {len(lines)} line" in e.value.message and "exactly two muscles" in e.value.message


def test_a_paired_genome_has_no_output_genes_for_second_muscles():
    model = paired_quadruped()
    hidden, inputs = 8, 2 * 8 + 13
    full = genome_length(inputs, hidden, 8)
    assert genome_length_for(model, hidden, paired=False) == full
    assert genome_length_for(model, hidden) == full - 4 * (hidden + 5)


def clock_genes(n_in, hidden, n_out, f_code, hidden_kind=CLOCK_CODE, output_kind=CLOCK_CODE,
                rng=None, n_pairs=1):
    """Random genes whose hidden neurons are clocks of one frequency (f code `f_code`) and whose
    output neurons are `output_kind` (output clocks at random frequencies)."""
    rng = rng or np.random.default_rng(3)
    genes = random_genes(rng, 1, genome_length(n_in, hidden, n_out, n_pairs))[0]
    params = genes[hidden * n_in:hidden * (n_in + 5)].reshape(hidden, 5)
    params[:, 0], params[:, 4] = hidden_kind, f_code
    out_params = genes[-(n_out - n_pairs) * 5:].reshape(-1, 5)
    out_params[:, 0] = output_kind
    return genes


@pytest.mark.parametrize("output_kind", [CLOCK_CODE, LINEAR_CODE], ids=["output-clocks",
                                                                         "hidden-clocks"])
def test_second_muscle_of_a_pure_clock_network_is_the_first_half_a_period_later(output_kind):
    # Muscles 0-3, muscle 1 paired with 3: the genome drives 0, 1 and 2.
    n_in, hidden, n_out, f_code = 2 * 4 + 3, 5, 4, 60000
    genes = clock_genes(n_in, hidden, n_out, f_code, output_kind=output_kind)
    net = Network(genes, n_in, hidden, n_out, pairs=[(1, 3)])
    if output_kind == CLOCK_CODE:
        f = decode(genes[-5 * 2 + 4])           # the output neuron of muscle 1 (row 1 of 3)
    else:
        f = decode(f_code)
    half_period = math.pi / abs(0.63 * CLOCK_SCALE * f)
    x = np.random.default_rng(0).uniform(-1, 1, (1, n_in))
    for t in np.linspace(0.0, 3.0, 17):
        now, later = net.forward(x, t)[0], net.forward(x, t + half_period)[0]
        assert now[3] == pytest.approx(later[1], abs=1e-9)
    # Not a copy: somewhere in the stride the two differ.
    times = np.linspace(0.0, 3.0, 17)
    assert max(abs(net.forward(x, t)[0][3] - net.forward(x, t)[0][1]) for t in times) > 0.01


def test_second_muscle_reads_the_mirrored_inputs():
    # No clocks: the second muscle's output on a state is the first's on the mirrored state.
    n_in, hidden, n_out = 2 * 4 + 3, 6, 4
    genes = random_genes(np.random.default_rng(5), 1, genome_length(n_in, hidden, n_out, 2))[0]
    params = np.concatenate([genes[hidden * n_in:hidden * (n_in + 5)].reshape(-1, 5),
                             genes[-2 * 5:].reshape(-1, 5)])
    params[:, 0] %= int(4 * 65536 / 5)           # eqs. 9-12 only
    genes[hidden * n_in:hidden * (n_in + 5)] = params[:hidden].ravel()
    genes[-2 * 5:] = params[hidden:].ravel()
    net = Network(genes, n_in, hidden, n_out, pairs=[(0, 2), (1, 3)])
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = rng.uniform(-1, 1, n_in)
        mirrored = x.copy()
        mirrored[[0, 2, 1, 3, 4, 6, 5, 7]] = x[[2, 0, 3, 1, 6, 4, 7, 5]]
        out, out_mirrored = net.forward(x[None], 0.7)[0], net.forward(mirrored[None], 0.7)[0]
        np.testing.assert_allclose(out[[2, 3]], out_mirrored[[0, 1]], atol=1e-12)


def test_without_pairs_the_network_is_the_unpaired_one():
    model = paired_quadruped()
    genes = random_genes(np.random.default_rng(2), 3, genome_length_for(model, 8, paired=False))
    x = np.random.default_rng(4).uniform(-1, 1, (3, 29))
    a = network_for(model, genes, 8, paired=False).forward(x, 1.3)
    b = Network(genes, 29, 8, 8).forward(x, 1.3)
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match=r"\(4 pairs sharing genes\) needs 324"):
        network_for(model, genes, 8)


def test_bad_pairs_of_a_network_are_refused():
    with pytest.raises(ValueError, match="different muscles"):
        Network(np.zeros((1, 200), np.uint16), 11, 5, 4, pairs=[(1, 1)])
    with pytest.raises(ValueError, match="different muscles"):
        Network(np.zeros((1, 200), np.uint16), 11, 5, 4, pairs=[(1, 4)])


def test_a_paired_genome_file_replays_the_same_controller(tmp_path):
    model = paired_quadruped()
    genes = random_genes(np.random.default_rng(7), 1, genome_length_for(model, 6))[0]
    genome = make_genome(model, genes, 6, fitness=1.0)
    assert genome.pairs == ((0, 2), (1, 3), (4, 6), (5, 7))
    save_genome(genome, tmp_path / "g.json")
    again = load_genome(tmp_path / "g.json", model)
    assert again.pairs == genome.pairs and again.warnings == []
    x = np.random.default_rng(8).uniform(-1, 1, (1, 29))
    assert np.array_equal(again.controller().forward(x, 2.0),
                          network_for(model, genes[None], 6).forward(x, 2.0))
    # Evolved with --no-pairs: the file says so, and its replay has no pairs either.
    unpaired = make_genome(model, random_genes(np.random.default_rng(7), 1,
                                               genome_length_for(model, 6, False))[0],
                           6, paired=False)
    assert unpaired.to_dict()["pairs"] == [] and genome_from_dict(unpaired.to_dict()).pairs == ()


@pytest.mark.parametrize("pairs,message", [
    ([[0, 2], [2, 3]], "different muscles of 0 to 7"),
    ([[0, 9]], "different muscles of 0 to 7"),
    ([[0]], "list of [first, second] muscle numbers"),
    ({"0": 2}, "list of [first, second] muscle numbers"),
])
def test_a_genome_file_with_bad_pairs_is_refused(pairs, message):
    model = paired_quadruped()
    d = make_genome(model, np.zeros(genome_length_for(model, 6), np.uint16), 6).to_dict()
    d["pairs"] = pairs
    with pytest.raises(GenomeError, match=message.replace("[", r"\[").replace("]", r"\]")):
        genome_from_dict(d, where="g.json")
    d["pairs"] = [[0, 2]]      # one pair fewer than its genes were made for
    with pytest.raises(GenomeError, match=r"g.json: 248 genes.*1 pairs sharing genes\) needs 281"):
        genome_from_dict(d, where="g.json")


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "creeper_addon", *args],
                          cwd=Path(__file__).parent.parent, capture_output=True, text=True,
                          timeout=300)


def test_evolve_records_no_pairs_and_a_resume_and_a_replay_keep_it(tmp_path):
    model_file = tmp_path / "quadruped.txt"
    model_file.write_text(format_model(paired_quadruped()))
    tiny = ["--population", "4", "--seconds", "0.5", "--workers", "1", "--backend", "numpy"]
    runs = {}
    for flag in ("--pairs", "--no-pairs"):
        out = tmp_path / flag.strip("-")
        r = run_cli("evolve", str(model_file), "--out", str(out), "--generations", "1", flag,
                    *tiny)
        assert r.returncode == 0, r.stderr
        runs[flag] = out
    model = paired_quadruped()
    paired = load_genome(runs["--pairs"] / "best.json", model)
    unpaired = load_genome(runs["--no-pairs"] / "best.json", model)
    assert paired.pairs == tuple(model.muscle_pairs) and paired.settings["pairs"] is True
    assert unpaired.pairs == () and unpaired.settings["pairs"] is False
    assert len(unpaired.genes) - len(paired.genes) == 4 * (8 + 5)
    # A resume goes on without pairs, and refuses to switch them on.
    out = runs["--no-pairs"]
    r = run_cli("evolve", str(model_file), "--out", str(out), "--generations", "2", "--resume")
    assert r.returncode == 0, r.stderr
    assert load_genome(out / "best.json", model).pairs == ()
    r = run_cli("evolve", str(model_file), "--out", str(out), "--generations", "3", "--resume",
                "--pairs")
    assert r.returncode == 2 and "made with pairs False; cannot resume with True" in r.stderr
    # The replay of each reproduces its trial's fitness: the same controller was rebuilt.
    for genome_file in (runs["--pairs"] / "best.json", out / "best.json"):
        r = run_cli("simulate", str(model_file), "--genome", str(genome_file), "--out",
                    str(tmp_path / "traj.json"), "--backend", "numpy")
        assert r.returncode == 0, r.stderr
        replayed = json.loads((tmp_path / "traj.json").read_text())["fitness"]
        assert replayed == json.loads(genome_file.read_text())["fitness"]


@pytest.mark.skipif(not backend.numba_available(),
                    reason=f"numba backend unavailable: {backend.why_not_numba()}")
def test_the_compiled_kernel_runs_the_expanded_controller_as_numpy_does():
    """The kernel reads each layer's decoded constants, so the half-period phase (s + 1) and
    the doubled hidden layer reach it unchanged."""
    model = paired_quadruped()
    genes = random_genes(np.random.default_rng(11), 6, genome_length_for(model, 8))
    terrains = [random_terrain(TerrainParams(), k) for k in range(6)]
    runs = [backend.rollout(model, network_for(model, genes), terrains, 5.0,
                            control=ControlParams(max_delta=0.1), record_fps=20,
                            fall_angle=60.0, backend=name) for name in ("numpy", "numba")]
    for field in ("distance", "energy"):
        np.testing.assert_allclose(getattr(runs[1], field), getattr(runs[0], field), rtol=0,
                                   atol=1e-9, err_msg=field)
    np.testing.assert_allclose(runs[1].frames, runs[0].frames, rtol=0, atol=1e-9)

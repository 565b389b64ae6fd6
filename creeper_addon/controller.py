"""The Creeper network controller (paper §4.2, eqs. 5-13), batched over a population.

One feed-forward network per individual: the inputs feed one hidden layer, the hidden layer feeds one
output neuron per muscle. Every neuron (hidden and output) has, in its genes, a weight per input and
five parameters: the choice of transfer function, θ, a, s and the clock frequency f. A neuron

1. takes the weighted sum of its inputs divided by the sum of the weights' magnitudes (§4.2),
2. applies the transfer function its genes choose among eqs. 9-13,
3. clips the result to [-1, 1] (eq. 6).

Genes are 16-bit codes (see codes.py); the layout of one genome is

    hidden weights (H, I) | hidden parameters (H, 5) | output weights (M, H) | output parameters (M, 5)

each block flattened in C order, the parameters of a neuron in the order (function, θ, a, s, f).
A symmetric controller (paper §7, see Network) has no output genes for the second muscle of each
pair: M counts the others.

Every transfer function is finite for every gene value and every finite input. The paper leaves the
edge cases open; these are the choices made here:

- eq. 10, 1 - (θ+1)^(2x(a+1)): the power is computed as exp(e·ln b) with the base b = θ+1 (in [0, 2])
  kept at least 2^-20 and the exponent e·ln b clipped to ±30, so a zero base with a negative exponent
  gives a large finite value (clipped to -1 by eq. 6) instead of infinity. θ ≥ -1 always, so the base
  is never negative.
- eq. 11: the cases are read in order, so for θ < 0 (where x > s+θ and x < s-θ overlap) the first
  case wins and the neuron is a plain step at s+θ with no dead band.
- eq. 12 equals a·tanh((6+3θ)(x+s)·ln2/2) exactly; tanh cannot overflow, unlike 2^-(...).
- eq. 13, a·cos(0.63·t·f + sπ) + θ: with f in [-1, 1] literally, the fastest clock would have a period
  of 10 s, far slower than a stride, so the f gene is scaled by CLOCK_SCALE (periods down to 1/CLOCK_SCALE
  of that: 1/3 s). t is simulated time in seconds.
"""

from __future__ import annotations

import math

import numpy as np

from .codes import decode

N_FUNCTIONS = 5
"""Transfer functions, in gene order: eqs. 9, 10, 11, 12, 13."""
N_PARAMS = 5
"""Per-neuron parameter genes: function choice, θ, a, s, f."""
CLOCK_SCALE = 30.0
"""Multiplier of the f gene in eq. 13: periods from 1/3 s up (3 Hz). Open-loop sine drives tuned by
random search walk fastest at 2.5-3 Hz (the quadruped 19-29 body lengths in 30 s, 7-17 at 1 Hz or
less); in two seeds the quadruped's champions walked 8.1 and 2.5 body lengths at 10 (1 Hz), 7.6
and 17.9 at 30."""
DEFAULT_HIDDEN = 8

_MIN_BASE = 2.0 ** -20
_MAX_LOG = 30.0
_HALF_LN2 = 0.5 * math.log(2.0)


def input_count(n_points: int, n_muscles: int) -> int:
    """Inputs of a network: filtered length and delta length per muscle, touch per point."""
    return 2 * n_muscles + n_points


def n_inputs(model) -> int:
    return input_count(model.n_points, model.n_muscles)


def n_outputs(model) -> int:
    return model.n_muscles


def genome_length(n_in: int, n_hidden: int, n_out: int, n_pairs: int = 0) -> int:
    """Genes of a network; with `n_pairs` pairs of outputs sharing genes (see Network), only
    the first of each pair has output genes."""
    return n_hidden * (n_in + N_PARAMS) + (n_out - n_pairs) * (n_hidden + N_PARAMS)


def function_choice(codes: np.ndarray) -> np.ndarray:
    """Map 16-bit codes evenly onto the 5 transfer functions (0 = eq. 9 ... 4 = eq. 13)."""
    return (codes.astype(np.int64) * N_FUNCTIONS) >> 16


def sum_in_order(terms: np.ndarray) -> np.ndarray:
    """Σ over the first axis, added in index order, so that every individual's sum is the same
    whatever the batch (numpy adds a lone contiguous axis pairwise, in another order, and a BLAS
    product's order can depend on the batch's size and alignment). In C order, so that the first
    axis is never the contiguous one whatever the layout of `terms`."""
    flat = np.ascontiguousarray(terms).reshape(len(terms), -1)
    if flat.shape[1] == 1:
        return np.add.reduce(np.repeat(flat, 2, axis=1), axis=0)[:1].reshape(terms.shape[1:])
    return np.add.reduce(flat, axis=0).reshape(terms.shape[1:])


class _Layer:
    """K neurons per individual reading J inputs. Arrays put the population axis last, (K, N),
    so that every operation runs over the population in one flat loop."""

    def __init__(self, weights: np.ndarray, kind: np.ndarray, theta, a, s, f):
        """`weights` (N, K, J) already normalised (normalised_weights), `kind` (N, K) the
        transfer function chosen (0-4: eqs. 9-13) and θ, a, s, f (N, K) the decoded parameters."""
        self.weights = np.ascontiguousarray(weights.transpose(2, 1, 0))  # (J, K, N)
        kind = kind.T.ravel()                                              # (K·N,)
        theta, a, s, f = (np.asarray(v, dtype=np.float64).T.ravel() for v in (theta, a, s, f))
        # Each function runs only on the neurons whose genes chose it: per equation, those
        # neurons (flat indices) and the per-neuron constants it needs, gathered over them.
        c9, c10, c11, c12, c13 = (np.flatnonzero(kind == k) for k in range(N_FUNCTIONS))
        tanh_gain = (6.0 + 3.0 * theta) * _HALF_LN2
        self.eq9 = c9, (2.0 * a)[c9], s[c9]
        self.eq10 = c10, (2.0 * (a + 1.0) * np.log(np.maximum(theta + 1.0, _MIN_BASE)))[c10]
        self.eq11 = c11, (s + theta)[c11], (s - theta)[c11]
        self.eq12 = c12, a[c12], tanh_gain[c12], (tanh_gain * s)[c12]
        self.eq13 = c13, a[c13], (0.63 * CLOCK_SCALE * f)[c13], (math.pi * s)[c13], theta[c13]
        self.shape = self.weights.shape[1:]

    @classmethod
    def from_codes(cls, weight_codes: np.ndarray, param_codes: np.ndarray) -> "_Layer":
        """K neurons from their genes: weight codes (N, K, J), parameter codes (N, K, 5)."""
        return cls(normalised_weights(weight_codes), *decoded_params(param_codes))

    def __call__(self, x: np.ndarray, time_s: float) -> np.ndarray:
        """(J, N) inputs -> (K, N) outputs: eq. 5, each neuron's transfer function f applied to
        its weighted input, then Ω."""
        u = weighted_input(self.weights, x)
        out = np.empty_like(u)
        chosen, *constants = self.eq9
        out[chosen] = linear(u.take(chosen), *constants)
        chosen, *constants = self.eq10
        out[chosen] = power(u.take(chosen), *constants)
        chosen, *constants = self.eq11
        out[chosen] = dead_band_step(u.take(chosen), *constants)
        chosen, *constants = self.eq12
        out[chosen] = sigmoid(u.take(chosen), *constants)
        chosen, *constants = self.eq13
        out[chosen] = clock(time_s, *constants)
        return clip_output(out).reshape(self.shape)


def normalised_weights(weight_codes: np.ndarray) -> np.ndarray:
    """Weights (N, K, J) from their codes, each neuron's divided by the sum of their magnitudes:
    the §4.2 normalisation, done once. A zero sum cannot come from 16-bit codes (0 is not a code
    point) but would mean "no input", hence 0."""
    w = decode(weight_codes)
    total = np.sum(np.abs(w), axis=-1, keepdims=True)
    return np.divide(w, total, out=np.zeros_like(w), where=total > 0)


def decoded_params(param_codes: np.ndarray) -> tuple:
    """(kind, θ, a, s, f), each (N, K), from parameter codes (N, K, 5)."""
    kind = function_choice(param_codes[..., 0])
    theta, a, s, f = np.moveaxis(decode(param_codes[..., 1:]), -1, 0)
    return kind, theta, a, s, f


def weighted_input(weights: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Eq. 5's Σ w_i x_i of every neuron (flat, K·N), the weights (J, K, N) already divided by
    the sum of their magnitudes (§4.2); x is (J, N)."""
    return sum_in_order(weights * x[:, None, :]).ravel()


def linear(u, twice_a, s):
    """Eq. 9, f(x) = 2xa + s."""
    return u * twice_a + s


def power(u, gain):
    """Eq. 10, f(x) = 1 - (θ+1)^(2x(a+1)), as 1 - exp(x · gain) with gain = 2(a+1) ln(θ+1)
    (the base floored, the exponent clipped: see the module's docstring)."""
    return 1.0 - np.exp(np.minimum(np.maximum(u * gain, -_MAX_LOG), _MAX_LOG))


def dead_band_step(u, high, low):
    """Eq. 11: 1 above s+θ (`high`), -1 below s-θ (`low`), 0 between; the first case wins
    where they overlap."""
    return np.where(u > high, 1.0, (u < low) * -1.0)


def sigmoid(u, a, gain, shift):
    """Eq. 12, f(x) = 2a / (1 + 2^-((6+3θ)(x+s))) - a, as a·tanh(gain·x + shift) with
    gain = (6+3θ) ln2 / 2 and shift = gain·s."""
    return a * np.tanh(u * gain + shift)


def clock(time_s, a, omega, phase, theta):
    """Eq. 13, f = a cos(0.63 t f + sπ) + θ at simulated time t (`time_s`), omega = 0.63 f
    CLOCK_SCALE and phase = sπ: the neuron ignores its inputs."""
    return a * np.cos(omega * time_s + phase) + theta


def clip_output(out: np.ndarray) -> np.ndarray:
    """Eq. 6, Ω: clip to [-1, 1], in place."""
    return np.minimum(np.maximum(out, -1.0), 1.0, out=out)


class Network:
    """N networks with the same shape, one per row of `genes` (N, G) uint16.

    With `pairs` (first, second) of muscle numbers, a symmetric controller (paper §7): the genes
    are those of a network without the second muscles' output neurons, expanded here into an
    ordinary one (the same layers, so every backend runs it as any other). Its hidden layer is
    doubled: copy 2 has copy 1's genes but reads the mirrored inputs (each pair's two muscles
    swap their length and delta-length inputs) and its eq.-13 clocks run half their period
    later (s + 1: a phase of +π). A second muscle's output neuron has its first's genes but reads
    copy 2, and runs its own clock half a period later too; every other output reads copy 1.
    So a pair is driven alike, half a clock period apart; touch inputs are not mirrored (a pair
    of muscles names no pair of points).
    """

    def __init__(self, genes, n_in: int, n_hidden: int, n_out: int, pairs=()):
        genes = np.asarray(genes)
        if genes.ndim == 1:
            genes = genes[None, :]
        self.pairs = tuple((int(p), int(q)) for p, q in pairs)
        _check_pairs(self.pairs, n_in, n_out)
        length = genome_length(n_in, n_hidden, n_out, len(self.pairs))
        if genes.ndim != 2 or genes.shape[1] != length:
            paired = f" ({len(self.pairs)} pairs sharing genes)" if self.pairs else ""
            raise ValueError(f"a network with {n_in} inputs, {n_hidden} hidden and {n_out} "
                             f"outputs{paired} needs {length} genes per individual, got shape "
                             f"{genes.shape}")
        if genes.dtype != np.uint16:
            raise ValueError(f"genes must be uint16 codes, got {genes.dtype}")
        self.n_in, self.n_hidden, self.n_out = n_in, n_hidden, n_out
        n, n_genes_out = len(genes), n_out - len(self.pairs)
        cut = np.cumsum([n_hidden * n_in, n_hidden * N_PARAMS, n_genes_out * n_hidden])
        w1, p1, w2, p2 = np.split(genes, cut, axis=1)
        w1, p1 = w1.reshape(n, n_hidden, n_in), p1.reshape(n, n_hidden, N_PARAMS)
        w2, p2 = w2.reshape(n, n_genes_out, n_hidden), p2.reshape(n, n_genes_out, N_PARAMS)
        if not self.pairs:
            self.hidden = _Layer.from_codes(w1, p1)
            self.output = _Layer.from_codes(w2, p2)
            return
        self.hidden = _Layer(*_mirrored_hidden(normalised_weights(w1), decoded_params(p1),
                                               self.pairs, n_out))
        self.output = _Layer(*_paired_output(normalised_weights(w2), decoded_params(p2),
                                             self.pairs, n_out))

    @property
    def n(self) -> int:
        return self.hidden.shape[1]

    def forward(self, inputs, time_s: float) -> np.ndarray:
        """(N, I) inputs at simulated time `time_s` -> (N, M) outputs in [-1, 1]."""
        x = np.asarray(inputs, dtype=np.float64)
        if x.shape != (self.n, self.n_in):
            raise ValueError(f"expected inputs of shape {(self.n, self.n_in)}, got {x.shape}")
        return self.output(self.hidden(x.T, time_s), time_s).T


def _check_pairs(pairs, n_in: int, n_out: int) -> None:
    muscles = [m for pair in pairs for m in pair]
    if pairs and n_in < 2 * n_out:
        raise ValueError(f"paired muscles need their length inputs: {n_in} inputs for "
                         f"{n_out} muscles")
    if any(not 0 <= m < n_out for m in muscles) or len(set(muscles)) != len(muscles):
        raise ValueError(f"pairs {list(pairs)} must join different muscles of 0 to {n_out - 1}, "
                         "each in one pair at most")


def _half_period_later(kind, s):
    """s of neurons run half their clock period later: eq. 13's phase sπ grows by π."""
    return np.where(kind == N_FUNCTIONS - 1, s + 1.0, s)


def _mirrored_hidden(weights, params, pairs, n_muscles: int):
    """The hidden layer doubled (see Network): copy 1 as the genes say, copy 2 reading the
    mirrored inputs, its clocks half a period later. Returns _Layer's arguments."""
    mirror = np.arange(weights.shape[-1])
    for p, q in pairs:
        for offset in (0, n_muscles):       # the length inputs, then the delta-length inputs
            mirror[[offset + p, offset + q]] = offset + q, offset + p
    kind, theta, a, s, f = params
    doubled = np.concatenate([weights, weights[..., mirror]], axis=1)
    return (doubled, np.concatenate([kind, kind], axis=1),
            *(np.concatenate(pair, axis=1) for pair in
              ((theta, theta), (a, a), (s, _half_period_later(kind, s)), (f, f))))


def _paired_output(weights, params, pairs, n_muscles: int):
    """The output layer of every muscle (see Network) from the genes of all but the second
    muscles; their weights read hidden copy 1 or copy 2 (zero on the other). Returns _Layer's
    arguments."""
    second_of = {q: p for p, q in pairs}
    row_of = {m: r for r, m in enumerate(m for m in range(n_muscles) if m not in second_of)}
    rows = [row_of[second_of.get(m, m)] for m in range(n_muscles)]
    is_second = np.array([m in second_of for m in range(n_muscles)])
    n, _, n_hidden = weights.shape
    doubled = np.zeros((n, n_muscles, 2 * n_hidden))
    doubled[:, ~is_second, :n_hidden] = weights[:, rows][:, ~is_second]
    doubled[:, is_second, n_hidden:] = weights[:, rows][:, is_second]
    kind, theta, a, s, f = (v[:, rows] for v in params)
    s = np.where(is_second, _half_period_later(kind, s), s)
    return doubled, kind, theta, a, s, f


def network_for(model, genes, n_hidden: int = DEFAULT_HIDDEN, paired: bool = True) -> Network:
    """The networks of `genes` for `model`, symmetric over its pairs unless not `paired`."""
    return Network(genes, n_inputs(model), n_hidden, n_outputs(model),
                   model.muscle_pairs if paired else ())


def genome_length_for(model, n_hidden: int, paired: bool = True) -> int:
    return genome_length(n_inputs(model), n_hidden, n_outputs(model),
                         len(model.muscle_pairs) if paired else 0)


def random_genes(rng: np.random.Generator, n: int, length: int) -> np.ndarray:
    """A random population: every code uniform over the 16-bit range."""
    return rng.integers(0, 1 << 16, size=(n, length), dtype=np.uint16)

"""The genetic algorithm of paper §5.2 (eqs. 15-20) on a population of 16-bit genomes.

Pure functions: a population is an (N, G) uint16 array, fitness an (N,) float array, and every random
draw comes from the `np.random.Generator` passed in, in a fixed order, so a run is reproducible and
resumable from the generator's state.
"""

from __future__ import annotations

import numpy as np

BITS = 16
MU_CROSS = 0.001
MU_MUT = 0.1
ELITES = 3


def selection_probabilities(fitness) -> np.ndarray:
    """Eq. 15, p(n_k) = σ(n_k) / Σ σ(n_i), for fitness that may be negative.

    Rule for negative fitness: a creature that moved backwards (σ <= 0) gets no offspring by
    selection, i.e. σ is clamped at 0 before eq. 15; when no one has σ > 0 the choice is uniform.
    Positive fitness is used as eq. 15 says (no shift), and non-finite fitness counts as 0.
    """
    f = np.asarray(fitness, dtype=np.float64)
    w = np.where(np.isfinite(f) & (f > 0), f, 0.0)
    total = w.sum()
    if not total > 0:
        return np.full(len(f), 1.0 / len(f))
    return w / total


def select_parents(fitness, n_pairs: int, rng: np.random.Generator) -> np.ndarray:
    """(n_pairs, 2) indices of parents, each drawn independently by eq. 15."""
    p = selection_probabilities(fitness)
    return rng.choice(len(p), size=(n_pairs, 2), p=p)


def crossover(parent1: np.ndarray, parent2: np.ndarray, rng: np.random.Generator,
              mu_cross: float = MU_CROSS) -> np.ndarray:
    """Multi-point crossover, eqs. 16-18, row by row of (C, G) parent arrays.

    Each child starts copying parent 1 (i = 1); at each weight, with probability mu_cross (χ <= μ),
    it switches to the other parent and keeps copying from there, that weight included.
    """
    switch = rng.random(parent1.shape) < mu_cross
    from_second = (np.cumsum(switch, axis=1) & 1).astype(bool)
    return np.where(from_second, parent2, parent1)


def mutate(genes: np.ndarray, rng: np.random.Generator, mu_mut: float = MU_MUT) -> np.ndarray:
    """Point mutation, eqs. 19-20: each weight, with probability mu_mut, has exactly one of its 16
    bits (chosen uniformly, χ_K) flipped."""
    hit = rng.random(genes.shape) < mu_mut
    bit = rng.integers(0, BITS, size=genes.shape, dtype=np.uint16)
    return genes ^ (hit.astype(np.uint16) << bit)


def elite_indices(fitness, n_elite: int) -> np.ndarray:
    """The `n_elite` fittest, best first; ties go to the lower index. Non-finite fitness ranks last."""
    f = np.asarray(fitness, dtype=np.float64)
    f = np.where(np.isfinite(f), f, -np.inf)
    return np.argsort(-f, kind="stable")[:n_elite]


def next_generation(genes: np.ndarray, fitness, rng: np.random.Generator,
                    mu_cross: float = MU_CROSS, mu_mut: float = MU_MUT,
                    n_elite: int = ELITES) -> np.ndarray:
    """The offspring population: the elites unchanged in rows 0..n_elite-1 (best first), then
    children of fitness-proportionate pairs, each recombined (eqs. 16-18) then mutated (eqs. 19-20)."""
    n = len(genes)
    n_elite = min(max(n_elite, 0), n)
    elites = genes[elite_indices(fitness, n_elite)]
    pairs = select_parents(fitness, n - n_elite, rng)
    children = mutate(crossover(genes[pairs[:, 0]], genes[pairs[:, 1]], rng, mu_cross), rng, mu_mut)
    return np.concatenate([elites, children]).astype(np.uint16, copy=False)

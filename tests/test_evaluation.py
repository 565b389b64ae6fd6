"""Evaluating a population on worker processes: the chunks it is split into, handed to whichever
worker is free, come back in population order with the very numbers one process gives."""

import os
import sys
import time

import numpy as np
import pytest

from creeper_addon import backend, evaluation
from creeper_addon.controller import genome_length_for, random_genes
from creeper_addon.model import parse_model
from creeper_addon.settings import EvolveSettings

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
with open(os.path.join(ROOT, "tests", "worm.txt"), encoding="utf-8") as f:
    WORM = parse_model(f.read(), "worm.txt")[0]


def settings(**kw):
    return EvolveSettings(**{"population": 9, "generations": 2, "seconds": 1.0, "seed": 4,
                             "hidden": 3, **kw})


@pytest.mark.parametrize("n", [1, 2, 3, 7, 100, 101, 1000])
@pytest.mark.parametrize("workers", [1, 2, 3, 16])
def test_chunks_cover_the_population_in_order(n, workers):
    for compiled in (False, True):
        parts = evaluation.chunks(n, workers, compiled)
        assert np.array_equal(np.concatenate(parts), np.arange(n))
        assert all(len(p) for p in parts)
        assert len(parts) >= min(n, workers)      # none left idle
        if not compiled or workers == 1:
            assert len(parts) == min(n, workers)


def test_compiled_chunks_shrink_so_the_last_ones_are_short():
    sizes = [len(c) for c in evaluation.chunks(100, 2, compiled=True)]
    assert sizes == sorted(sizes, reverse=True)
    assert sizes[0] == 50 and sizes[-1] <= evaluation.MIN_CHUNK
    assert len(sizes) <= 8       # each chunk's rollout call costs about a millisecond


def genes(s, seed=1):
    return random_genes(np.random.default_rng(seed), s.population,
                        genome_length_for(WORM, s.hidden, s.pairs))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks the patched task")
@pytest.mark.parametrize("name", ["numpy", "numba"])
def test_a_slow_chunk_does_not_reorder_the_population(name, monkeypatch):
    """The first chunk takes longest, so the other worker answers first and takes the chunks
    after it: the fitness still comes back in population order, as one process computes it."""
    if name == "numba" and not backend.numba_available():
        pytest.skip("numba is not installed")
    s = settings(backend=name, population=20)
    population = genes(s)
    alone = evaluation.Evaluator(WORM, s, workers=1).evaluate_trials(population, 3)
    evaluate = evaluation._Task.evaluate

    def slow_first(task, chunk, generation, first):
        if first == 0:
            time.sleep(0.5)
        return evaluate(task, chunk, generation, first)

    monkeypatch.setattr(evaluation._Task, "evaluate", slow_first)
    with evaluation.Evaluator(WORM, s, workers=2) as evaluator:
        evaluator.submit(population, 3)
        shared = evaluator.collect()
        again = evaluator.evaluate_trials(population, 3)
    for got in (shared, again):
        for a, b in zip(alone[:3], got[:3]):
            assert np.array_equal(a, b)
        assert all(np.array_equal(alone[3][k], got[3][k], equal_nan=True)
                   for k in alone[3] if alone[3][k] is not None)


def test_a_failed_chunk_fails_the_evaluation_in_one_line_and_the_workers_go_on(monkeypatch):
    s = settings(population=12)
    evaluate = evaluation._Task.evaluate

    def fails_once(task, chunk, generation, first):
        if generation == 1 and first > 0:
            raise MemoryError("no room")
        return evaluate(task, chunk, generation, first)

    monkeypatch.setattr(evaluation._Task, "evaluate", fails_once)
    with evaluation.Evaluator(WORM, s, workers=2) as evaluator:
        with pytest.raises(evaluation.WorkerError,
                           match=r"^an evaluation worker failed: MemoryError: no room$"):
            evaluator.evaluate(genes(s), 1)
        fitness = evaluator.evaluate(genes(s), 2)[0]
    assert np.array_equal(fitness, evaluation.Evaluator(WORM, s, 1).evaluate(genes(s), 2)[0])

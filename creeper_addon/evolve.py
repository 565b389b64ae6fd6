"""Training mode (paper §5.2): evolve a population of networks that drive a model, on all cores
(evaluation.py), with a checkpoint after every generation.

Determinism: the population and the genetic operators draw from one PCG64 generator seeded by the
run's seed, whose state is saved in the checkpoint; each individual's terrain comes from (seed,
generation, index) alone. So the result does not depend on the number of workers, and a resumed run
equals an uninterrupted one bit for bit.

The files of the output folder are runfiles.py's.

Generations are numbered from 1 in what users read (the console, events, genome files, the
graph); inside the run and its checkpoint, `generation` indices count from 0, as the terrain seeds
use them.
"""

from __future__ import annotations

import contextlib
import os
import signal
import time

import numpy as np

from . import backend, ga, runfiles
from .controller import genome_length_for, random_genes
from .evaluation import Evaluator, terrain_seed
from .fileio import JsonFileError, read_json
from .genome import GenomeError, check_made_for, genes_from_list, make_genome, model_info
from .model import Model
from .params import finite_number, finite_numbers, whole_number
from .runfiles import BEST_EVER_FILE, BEST_FILE, CHECKPOINT_FILE, OUTPUTS  # noqa: F401  (the run folder's, named here too)
from .settings import FINAL_CANDIDATES, EvolveSettings, SettingsError
from .style import summarize
from .terrain import Terrain, check_under, random_terrain

CHECKPOINT_FORMAT = "creeper-checkpoint"
HISTORY_FORMAT = "creeper-history"
VERSION = 3
"""Of history files; version 1 held genomes of genome version 1 (see genome.py), version 2 runs
of the contact physics before §3.3's release by net force."""
CHECKPOINT_VERSION = 7
"""Version 7 judges a creature drawn lying flat by its turn alone (simulate.BODY_HEIGHT_SHARE).
Version 6 scores falls by a body resting on the ground (simulate.FALL_REST_S), not touching
it. Version 5 runs end a trial at its fall (simulate.rollout's end_at_fall); version 4 ones went on
to the end, and a fall that later left the physics scored 0. Version 4 names the generations of
history.jsonl that are the run's (runfiles.py); older checkpoints ran the contact physics before
§3.3's release by net force. A resume of any of these would not continue the run as it would have
gone: they are refused, not resumed."""

def check_ground(model: Model, settings: EvolveSettings, near: str = "x = 0") -> None:
    """TerrainError unless the random terrain of `settings` (every seed's spans the same x)
    reaches under the whole creature as drawn; `near` says where to draw it instead."""
    ground = random_terrain(settings.terrain, 0)
    check_under(Terrain(ground.points, source="the random terrain"), model,
                f"draw it near {near}, where every trial's terrain starts level")


# --- the state of a run ----------------------------------------------------------------------

class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed; str() says why."""


class Evolution:
    """An evolution between generations: `genes` is the population of generation `generation`
    (0-based, not yet evaluated), `history` the fitness of every generation before it and
    `summaries` their records (style.summarize; None for one not recorded)."""

    def __init__(self, model, settings: EvolveSettings, generation, genes, rng, history, best,
                 best_ever=None, summaries=None):
        self.model = model
        self.summaries = list(summaries) if summaries is not None else [None] * len(history)
        self.settings = settings
        self.generation = generation
        self.genes = genes
        self.rng = rng
        self.history = history
        self.best = best
        """The latest generation's champion: its genes, fitness, generation (the 0-based index
        terrain seeds use) and index in its population (None in older checkpoints). Its
        fittest, except after the run's last generation with settings.final_trials: the one of
        its fittest that walked best on the final re-evaluation's terrains (final_champion)."""
        self.best_ever = best_ever if best_ever is not None else best
        """The champion of highest fitness in any generation so far (the earliest of equals).
        The latest can be lower: every generation, the elites too, meets new terrain."""

    @classmethod
    def start(cls, model, settings: EvolveSettings) -> "Evolution":
        settings.check()
        if model.n_muscles == 0:
            raise SettingsError(f"model '{model.name}' has no muscles, so there is nothing to evolve")
        rng = np.random.Generator(np.random.PCG64(settings.seed))
        length = genome_length_for(model, settings.hidden, settings.pairs)
        return cls(model, settings, 0, random_genes(rng, settings.population, length), rng, [],
                   None)

    def advance(self, fitness: np.ndarray, summary: dict | None = None,
                champion: int | None = None) -> None:
        """Record the fitness of the current population (and its summary) and breed the next
        one. `champion`: the index of the run's champion in it (default: its fittest)."""
        self.summaries.append(summary)
        if champion is None:
            champion = int(ga.elite_indices(fitness, 1)[0])
        self.best = {"genes": self.genes[champion].copy(), "fitness": float(fitness[champion]),
                     "generation": self.generation, "index": champion}
        if self.best_ever is None or self.best["fitness"] > self.best_ever["fitness"]:
            self.best_ever = self.best
        self.history.append(np.asarray(fitness, dtype=np.float64))
        s = self.settings
        self.genes = ga.next_generation(self.genes, fitness, self.rng, s.mu_cross, s.mu_mut,
                                        s.elites)
        self.generation += 1

    def finished(self, fitness=None) -> bool:
        """True once the run has all its generations or has reached its target fitness; with
        `fitness`, whether the current generation, scored so, is its last."""
        s = self.settings
        done = self.generation + (fitness is not None)
        last = fitness if fitness is not None else self.history[-1] if self.history else None
        return done >= s.generations or (
            s.target_fitness is not None and last is not None
            and float(np.max(last)) >= s.target_fitness)

    def best_genome(self):
        """The latest generation's champion as a genome, None before the first generation."""
        return self._genome(self.best)

    def best_ever_genome(self):
        """The best champion of any generation so far as a genome (see best_ever)."""
        return self._genome(self.best_ever)

    def _genome(self, champion):
        if champion is None:
            return None
        s = self.settings
        index = champion.get("index")
        return make_genome(self.model, champion["genes"], s.hidden, champion["fitness"],
                           champion["generation"] + 1, s.to_dict(),
                           None if index is None else
                           terrain_seed(s.seed, champion["generation"], index), s.pairs)

    def checkpoint(self, history: dict) -> dict:
        """The checkpoint file's object; `history` says where the history is (runfiles.py)."""
        def plain(champion):
            return None if champion is None else {**champion, "genes": champion["genes"].tolist()}

        return {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
                "model": model_info(self.model), "settings": self.settings.to_dict(),
                "generation": self.generation, "population": self.genes.tolist(),
                "rng": self.rng.bit_generator.state, "history": history, "best": plain(self.best),
                "best_ever": plain(self.best_ever)}

    def history_dict(self) -> dict:
        return {"format": HISTORY_FORMAT, "version": VERSION, "model": self.model.name,
                "population": self.settings.population,
                "fitness": [h.tolist() for h in self.history],
                "best": [float(h.max()) for h in self.history],
                "mean": [float(h.mean()) for h in self.history], "summary": self.summaries}

    @classmethod
    def from_checkpoint(cls, d, model, where: str = "checkpoint") -> "Evolution":
        def need(ok, message):
            if not ok:
                raise CheckpointError(f"{where}: {message}")

        need(isinstance(d, dict) and d.get("format") == CHECKPOINT_FORMAT,
             f"not a Creeper checkpoint (expected \"format\": \"{CHECKPOINT_FORMAT}\")")
        need(d.get("version") == CHECKPOINT_VERSION,
             f"checkpoint version {d.get('version')!r} is not supported (this Creeper reads "
             f"{CHECKPOINT_VERSION}; older runs scored their trials otherwise: evolve again)")
        info = d.get("model")
        need(isinstance(info, dict) and all(k in info for k in
                                            ("name", "points", "lines", "muscles", "hash")),
             "\"model\" must describe the model")
        try:
            check_made_for(info, model, what="checkpoint", strict=True)
            settings = EvolveSettings.from_dict(d.get("settings"))
        except (GenomeError, SettingsError) as e:
            raise CheckpointError(f"{where}: {e}") from None
        generation = d.get("generation")
        need(whole_number(generation) and generation >= 0,
             "\"generation\" must be a whole number")
        length = genome_length_for(model, settings.hidden, settings.pairs)
        population = d.get("population")
        need(isinstance(population, list) and len(population) == settings.population,
             f"\"population\" must list {settings.population} genomes")
        try:
            genes = np.stack([genes_from_list(g, f"{where}: genome {k}", length)
                              for k, g in enumerate(population)])
        except GenomeError as e:
            raise CheckpointError(str(e)) from None
        history = d.get("history")
        need(isinstance(history, list) and len(history) == generation,
             f"\"history\" must hold one list per generation ({generation})")
        fitness = [finite_numbers(h, settings.population) for h in history]
        bad = next((k for k, h in enumerate(fitness) if h is None), None)
        need(bad is None,
             f"history of generation {bad} must list {settings.population} finite numbers")
        summaries = d.get("summary", [None] * generation)
        need(isinstance(summaries, list) and len(summaries) == generation
             and all(x is None or isinstance(x, dict) for x in summaries),
             f"\"summary\" must hold one object (or null) per generation ({generation})")
        rng = np.random.Generator(np.random.PCG64())
        try:
            rng.bit_generator.state = d.get("rng")
        except (TypeError, ValueError, KeyError, OverflowError) as e:
            raise CheckpointError(f"{where}: bad random generator state ({e})") from None
        best = best_ever = None
        if generation:
            need(isinstance(d.get("best"), dict), "\"best\" is missing")
            best = _champion(d["best"], "best", where, length, generation, settings.population)
            if d.get("best_ever") is not None:       # older checkpoints know the latest only
                best_ever = _champion(d["best_ever"], "best_ever", where, length, generation,
                                      settings.population)
        return cls(model, settings, generation, genes, rng, fitness, best, best_ever,
                   summaries)


def _champion(d, key: str, where: str, length: int, generations: int, population: int) -> dict:
    """A checkpoint's "best" or "best_ever", validated."""
    def need(ok, message):
        if not ok:
            raise CheckpointError(f"{where}: {message}")

    need(isinstance(d, dict), f"\"{key}\" must be an object")
    need(finite_number(d.get("fitness")), f"\"{key}\" needs a finite fitness")
    need(whole_number(d.get("generation")) and 0 <= d["generation"] < generations,
         f"\"{key}\" needs the whole number of its generation")
    index = d.get("index")
    need(index is None or whole_number(index) and 0 <= index < population,
         f"\"{key}\" needs its index in the population")
    try:
        genes = genes_from_list(d.get("genes"), f"{where}: {key}", length)
    except GenomeError as e:
        raise CheckpointError(f"{where}: bad \"{key}\" ({e})") from None
    return {"genes": genes, "fitness": float(d["fitness"]), "generation": int(d["generation"]),
            **({} if index is None else {"index": int(index)})}


def load_checkpoint(path, model) -> Evolution:
    """The run in the checkpoint file at `path`, with its history from the folder's
    history.jsonl."""
    try:
        d = read_json(path, "checkpoint")
        if d.get("version") == CHECKPOINT_VERSION and isinstance(d.get("settings"), dict):
            d["history"], d["summary"] = runfiles.read_history(
                os.path.dirname(os.fspath(path)) or ".", d.get("history"),
                d["settings"].get("population"))
    except (JsonFileError, runfiles.HistoryError) as e:
        raise CheckpointError(str(e)) from None
    return Evolution.from_checkpoint(d, model, where=os.fspath(path))


# --- the loop --------------------------------------------------------------------------------

class Stopped(BaseException):
    """The user asked to stop (Ctrl-C, SIGTERM, or the parent process went away). Like
    KeyboardInterrupt it is no Exception, so no `except Exception` on the way swallows it."""


class StopSignal:
    """Turns SIGINT/SIGTERM into Stopped, except while files are being written: then the stop
    waits until they are complete, so a stop never leaves a checkpoint behind its outputs."""

    def __init__(self):
        self.requested = False
        self.writing = False

    def __call__(self, signum=None, frame=None):
        # A second signal (Ctrl-C after SIGTERM, stdin EOF after Ctrl-C) must not interrupt the
        # orderly stop the first one started.
        if self.requested:
            return
        self.requested = True
        if not self.writing:
            raise Stopped()

    def install(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self)

    def check(self):
        if self.requested:
            raise Stopped()


def evolve(run: Evolution, out: str | None = None, workers: int | None = None, report=None,
           stop: StopSignal | None = None, evaluator=None) -> Evolution:
    """Run generations until settings.generations or target_fitness; `report(event)` receives
    the start and a dict per generation (as the --json lines). Raises Stopped when `stop`
    fires. `evaluator` evaluates the generations (a dask_eval.DaskEvaluator, say), the caller's
    to close; by default an Evaluator on `workers` local processes, made and closed here."""
    s = run.settings
    stop = stop or StopSignal()
    report = report or (lambda event: None)
    files = None if out is None else runfiles.RunFiles(out)
    with contextlib.ExitStack() as owned:
        if evaluator is None:
            # Compiled before the workers fork, which then hold it: once, and said first.
            backend.warm_up(s.backend, lambda about_s: report(
                {"event": "compiling", "backend": "numba", "about_s": about_s}))
            evaluator = owned.enter_context(Evaluator(
                run.model, s, workers if workers is not None else s.workers))
        if files is not None:
            stop.writing = True
            files.begin(run)
            stop.writing = False
            stop.check()
        # After the first write: a reader told of the start finds the run's settings in its
        # folder, and the evaluation can begin.
        report({"event": "start", "generation": run.generation, "generations": s.generations,
                "population": s.population, "out": out, "model": run.model.name,
                "evaluation": evaluator.where, "backend": s.backend})
        try:
            _generations(run, evaluator, files, report, stop)
        finally:
            if files is not None:
                stop.writing = True
                files.end(run)
                stop.writing = False
    return run


FINAL_GENERATION = 1 << 39
"""The final re-evaluation's terrains come from this generation index, which no run reaches
(and which is not bench --gait's, gaitbench.FRESH_GENERATION)."""


def final_champion(run: Evolution, evaluator, fitness: np.ndarray) -> int:
    """The index in the current population (scored `fitness`) of the one among its
    FINAL_CANDIDATES fittest with the best mean fitness on settings.final_trials terrains of its
    own (never met in training), the fittest first among equals; the fittest if final_trials
    is 0. The paper hands over the fittest, but on its one terrain the fittest is as much the
    luckiest as the best."""
    s = run.settings
    candidates = ga.elite_indices(fitness, min(FINAL_CANDIDATES, len(fitness)))
    if not s.final_trials:
        return int(candidates[0])
    again = evaluator.evaluate(np.repeat(run.genes[candidates], s.final_trials, axis=0),
                               FINAL_GENERATION)[0]
    mean = again.reshape(len(candidates), s.final_trials).mean(axis=1)
    return int(candidates[int(ga.elite_indices(mean, 1)[0])])


def _generations(run: Evolution, evaluator, files, report, stop: StopSignal) -> None:
    s = run.settings
    started, first = time.monotonic(), run.generation
    if not run.finished():
        evaluator.submit(run.genes, run.generation)
    while not run.finished():
        fitness, _, _, measures = evaluator.collect()
        summary = summarize(fitness, measures, s.seconds, run.model.body_length)
        champion = final_champion(run, evaluator, fitness) if run.finished(fitness) else None
        stop.writing = True
        run.advance(fitness, summary, champion)
        if not run.finished():
            # Evaluated while this generation's files are written (collect reports a failure).
            evaluator.submit(run.genes, run.generation)
        if files is not None:
            files.generation(run)
        stop.writing = False
        elapsed = time.monotonic() - started
        per_generation = elapsed / (run.generation - first)
        report({"event": "generation", "generation": run.generation,
                "generations": s.generations, "best": float(fitness.max()),
                "mean": float(fitness.mean()), "elapsed": round(elapsed, 3),
                "eta": round(per_generation * (s.generations - run.generation), 3),
                "fitness": fitness.tolist(), **summary})
        stop.check()

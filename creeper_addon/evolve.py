"""Training mode (paper §5.2): evolve a population of networks that drive a model, on all cores
(evaluation.py), with a checkpoint after every generation.

Determinism: the population and the genetic operators draw from one PCG64 generator seeded by the
run's seed, whose state is saved in the checkpoint; each individual's terrain comes from (seed,
generation, index) alone. So the result does not depend on the number of workers, and a resumed run
equals an uninterrupted one bit for bit.

Files in the output folder, each written atomically after every generation:
checkpoint.json (everything needed to resume), history.json (every individual's fitness in every
generation), best.json (the champion of the latest generation, a genome file), fitness.png.
"""

from __future__ import annotations

import os
import signal
import time

import numpy as np

from . import ga
from .controller import genome_length, n_inputs, n_outputs, random_genes
from .evaluation import Evaluator
from .fileio import (JsonFileError, read_json, remove_temporaries, write_bytes_atomic,
                     write_json_atomic)
from .genome import (GenomeError, check_made_for, genes_from_list, make_genome, model_info,
                     save_genome)
from .model import Model
from .params import finite_number, finite_numbers, whole_number
from .png import encode_png, render_fitness_graph
from .settings import EvolveSettings, SettingsError
from .terrain import Terrain, check_under, random_terrain

CHECKPOINT_FORMAT = "creeper-checkpoint"
HISTORY_FORMAT = "creeper-history"
VERSION = 3
"""Of checkpoint and history files; version 1 holds genomes of genome version 1 (see genome.py)."""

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
    (0-based, not yet evaluated), `history` the fitness of every generation before it."""

    def __init__(self, model, settings: EvolveSettings, generation, genes, rng, history, best):
        self.model = model
        self.settings = settings
        self.generation = generation
        self.genes = genes
        self.rng = rng
        self.history = history
        self.best = best

    @classmethod
    def start(cls, model, settings: EvolveSettings) -> "Evolution":
        settings.check()
        if model.n_muscles == 0:
            raise SettingsError(f"model '{model.name}' has no muscles, so there is nothing to evolve")
        rng = np.random.Generator(np.random.PCG64(settings.seed))
        length = genome_length(n_inputs(model), settings.hidden, n_outputs(model))
        return cls(model, settings, 0, random_genes(rng, settings.population, length), rng, [],
                   None)

    def advance(self, fitness: np.ndarray) -> None:
        """Record the fitness of the current population and breed the next one."""
        champion = int(ga.elite_indices(fitness, 1)[0])
        self.best = {"genes": self.genes[champion].copy(), "fitness": float(fitness[champion]),
                     "generation": self.generation}
        self.history.append(np.asarray(fitness, dtype=np.float64))
        s = self.settings
        self.genes = ga.next_generation(self.genes, fitness, self.rng, s.mu_cross, s.mu_mut,
                                        s.elites)
        self.generation += 1

    def finished(self) -> bool:
        """True once the run has all its generations or has reached its target fitness."""
        s = self.settings
        return self.generation >= s.generations or (
            s.target_fitness is not None and bool(self.history)
            and float(self.history[-1].max()) >= s.target_fitness)

    def best_genome(self):
        if self.best is None:
            return None
        return make_genome(self.model, self.best["genes"], self.settings.hidden,
                           self.best["fitness"], self.best["generation"], self.settings.to_dict())

    def checkpoint(self) -> dict:
        best = None if self.best is None else {**self.best, "genes": self.best["genes"].tolist()}
        return {"format": CHECKPOINT_FORMAT, "version": VERSION, "model": model_info(self.model),
                "settings": self.settings.to_dict(), "generation": self.generation,
                "population": self.genes.tolist(), "rng": self.rng.bit_generator.state,
                "history": [h.tolist() for h in self.history], "best": best}

    def history_dict(self) -> dict:
        return {"format": HISTORY_FORMAT, "version": VERSION, "model": self.model.name,
                "population": self.settings.population,
                "fitness": [h.tolist() for h in self.history],
                "best": [float(h.max()) for h in self.history],
                "mean": [float(h.mean()) for h in self.history]}

    @classmethod
    def from_checkpoint(cls, d, model, where: str = "checkpoint") -> "Evolution":
        def need(ok, message):
            if not ok:
                raise CheckpointError(f"{where}: {message}")

        need(isinstance(d, dict) and d.get("format") == CHECKPOINT_FORMAT,
             f"not a Creeper checkpoint (expected \"format\": \"{CHECKPOINT_FORMAT}\")")
        need(d.get("version") == VERSION, f"checkpoint version {d.get('version')!r} is not "
                                          f"supported (this Creeper reads {VERSION})")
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
        length = genome_length(n_inputs(model), settings.hidden, n_outputs(model))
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
        rng = np.random.Generator(np.random.PCG64())
        try:
            rng.bit_generator.state = d.get("rng")
        except (TypeError, ValueError, KeyError, OverflowError) as e:
            raise CheckpointError(f"{where}: bad random generator state ({e})") from None
        best = d.get("best")
        if generation:
            need(isinstance(best, dict), "\"best\" is missing")
            need(finite_number(best.get("fitness")), "\"best\" needs a finite fitness")
            need(whole_number(best.get("generation")),
                 "\"best\" needs the whole number of its generation")
            try:
                best = {"genes": genes_from_list(best.get("genes"), f"{where}: best", length),
                        "fitness": float(best["fitness"]), "generation": int(best["generation"])}
            except (GenomeError, KeyError, TypeError, ValueError) as e:
                raise CheckpointError(f"{where}: bad \"best\" ({e})") from None
        else:
            best = None
        return cls(model, settings, generation, genes, rng, fitness, best)


def load_checkpoint(path, model) -> Evolution:
    try:
        d = read_json(path, "checkpoint")
    except JsonFileError as e:
        raise CheckpointError(str(e)) from None
    return Evolution.from_checkpoint(d, model, where=os.fspath(path))


CHECKPOINT_FILE = "checkpoint.json"
"""The file of a run folder that Resume reads."""
OUTPUTS = ("history.json", "best.json", "fitness.png", CHECKPOINT_FILE)
"""The files write_outputs writes into a run folder, in that order."""


def write_outputs(run: Evolution, out: str) -> None:
    """The derived files first, the checkpoint last: a checkpoint on disk always has them."""
    history, best, graph, checkpoint = (os.path.join(out, name) for name in OUTPUTS)
    write_json_atomic(history, run.history_dict())
    genome = run.best_genome()
    if genome is not None:
        save_genome(genome, best)
    elif os.path.exists(best):
        os.remove(best)     # an overwritten run's champion, not this run's: it has none yet
    write_bytes_atomic(graph, encode_png(render_fitness_graph(run.history)))
    write_json_atomic(checkpoint, run.checkpoint())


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
           stop: StopSignal | None = None) -> Evolution:
    """Run generations until settings.generations or target_fitness; `report(event)` receives
    the start and a dict per generation (as the --json lines). Raises Stopped when `stop`
    fires."""
    s = run.settings
    stop = stop or StopSignal()
    report = report or (lambda event: None)
    if out is not None:
        os.makedirs(out, exist_ok=True)
        remove_temporaries(out, OUTPUTS)    # of a run killed while it wrote
        stop.writing = True
        write_outputs(run, out)
        stop.writing = False
        stop.check()
    # After the first write: a reader told of the start finds the run's settings in its folder.
    report({"event": "start", "generation": run.generation, "generations": s.generations,
            "population": s.population, "out": out, "model": run.model.name,
            "backend": s.backend})
    started, first = time.monotonic(), run.generation
    with Evaluator(run.model, s, workers if workers is not None else s.workers) as evaluator:
        while not run.finished():
            fitness, _, _ = evaluator.evaluate(run.genes, run.generation)
            stop.writing = True
            run.advance(fitness)
            if out is not None:
                write_outputs(run, out)
            stop.writing = False
            elapsed = time.monotonic() - started
            per_generation = elapsed / (run.generation - first)
            report({"event": "generation", "generation": run.generation,
                    "generations": s.generations, "best": float(fitness.max()),
                    "mean": float(fitness.mean()), "elapsed": round(elapsed, 3),
                    "eta": round(per_generation * (s.generations - run.generation), 3),
                    "fitness": fitness.tolist()})
            stop.check()
    return run

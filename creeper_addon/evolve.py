"""Training mode (paper §5.2): evolve a population of networks that drive a model, on all cores,
with a checkpoint after every generation.

Determinism: the population and the genetic operators draw from one PCG64 generator seeded by the
run's seed, whose state is saved in the checkpoint; each individual's terrain comes from (seed,
generation, index) alone. So the result does not depend on the number of workers, and a resumed run
equals an uninterrupted one bit for bit.

Files in the output folder, each written atomically after every generation:
checkpoint.json (everything needed to resume), history.json (every individual's fitness in every
generation), best.json (the champion of the latest generation, a genome file), fitness.png.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import multiprocessing
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field, fields

import numpy as np

from . import ga
from .controller import DEFAULT_HIDDEN, genome_length, network_for, n_inputs, n_outputs, random_genes
from .fileio import (JsonFileError, read_json, remove_temporaries, write_bytes_atomic,
                     write_json_atomic)
from .genome import (MAX_HIDDEN, GenomeError, check_model, genes_from_list, make_genome,
                     model_info, save_genome)
from .model import Model, ModelError, read_model
from .params import finite_number, finite_numbers, whole_number
from .png import encode_png, render_fitness_graph
from .simulate import ControlParams, PhysicsParams, fitness, rollout, trial_score
from .terrain import Terrain, TerrainError, TerrainParams, check_under, random_terrain

CHECKPOINT_FORMAT = "creeper-checkpoint"
HISTORY_FORMAT = "creeper-history"
VERSION = 3
"""Of checkpoint and history files; version 1 holds genomes of genome version 1 (see genome.py)."""
DEFAULT_ENERGY_WEIGHT = 0.001
"""w_e of eq. 14, metres per unit of Σ|Δ output|. The paper leaves it to the user; random networks
on the biped spend 0.2-54 units before they fall or the 30 s end (the default fall rule), so this
costs a wasteful one at most ~0.05 m: a tie-breaker between gaits, never a rival to distance."""


DEFAULT_FALL_ANGLE = 60.0
"""Eq. 14 rewards distance however it is made: without a fall rule the biped learned to fall and
crawl, and the quadruped and crawler to roll over and squirm on their backs. Counting the whole
distance up to a fall, the biped learned to dash 3 m and fall after 4-7 s, hence the share. With
the tilt test alone the biped's champions sat on their tails and shuffled, hence the body test."""
MUSCLE_MAX_DELTA = 0.1
"""The control setting evolution uses by default: a muscle may change by up to 10% of its drawn
length per control step. At 5% the biped's best gait plateaued near 6 m in 30 s whatever the
generations (4 body lengths); at 10% it walks 7-16 m after 40 generations."""


MAX_SECONDS = 3600.0
"""Longest trial (simulated seconds) evolve runs, and simulate records."""
MAX_ENERGY_WEIGHT = 1000.0
"""Past this w_e the energy term alone decides (a gait's energy is at least about 1) and a
fitness could overflow."""


class SettingsError(ValueError):
    """Settings that cannot run; str() names the setting."""


@dataclass
class EvolveSettings:
    population: int = 50
    generations: int = 100
    seconds: float = 30.0
    seed: int = 0
    hidden: int = DEFAULT_HIDDEN
    energy_weight: float = DEFAULT_ENERGY_WEIGHT
    fall_angle: float = DEFAULT_FALL_ANGLE
    """degrees: a creature whose body turns further than this from its drawn pose, or whose
    upper half touches the ground, has fallen; its trial counts the energy up to then and the
    distance made by then times the share of the trial it stayed up (0: no fall rule)."""
    mu_cross: float = ga.MU_CROSS
    mu_mut: float = ga.MU_MUT
    elites: int = ga.ELITES
    target_fitness: float | None = None
    workers: int | None = None
    """worker processes; None = every core. Never changes the result."""
    terrain: TerrainParams = field(default_factory=TerrainParams)
    physics: PhysicsParams = field(default_factory=PhysicsParams)
    control: ControlParams = field(
        default_factory=lambda: ControlParams(max_delta=MUSCLE_MAX_DELTA))

    # Settings a resumed run may change: they do not alter what any generation computes.
    RESUMABLE = ("generations", "target_fitness", "workers")

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        for k in ("terrain", "physics", "control"):
            d[k] = d[k].to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "EvolveSettings":
        if not isinstance(d, dict):
            raise SettingsError("settings must be an object")
        nested = {"terrain": TerrainParams, "physics": PhysicsParams, "control": ControlParams}
        values = {}
        for f in fields(cls):
            if f.name not in d:
                continue
            v = d[f.name]
            try:
                values[f.name] = nested[f.name].from_dict(v) if f.name in nested else v
            except (TypeError, ValueError, AttributeError) as e:
                raise SettingsError(f"settings.{f.name}: {e}") from None
        settings = cls(**values)
        try:
            settings.check()
        except SettingsError as e:
            raise SettingsError(f"settings: {e}") from None
        return settings

    def check(self) -> None:
        def need(ok, message):
            if not ok:
                raise SettingsError(message)

        def whole(name, low, high=None):
            v = getattr(self, name)
            need(whole_number(v) and v >= low
                 and (high is None or v <= high),
                 f"{name} must be a whole number >= {low}" + (f" and <= {high}" if high else "")
                 + f", not {v!r}")

        def number(name, low, high=math.inf):
            v = getattr(self, name)
            need(finite_number(v)
                 and low <= v <= high, f"{name} must be a number from {low:g} to {high:g}, "
                                       f"not {v!r}")

        whole("population", 1, 100_000)
        whole("generations", 0)
        whole("seed", 0)
        whole("hidden", 1, MAX_HIDDEN)
        whole("elites", 0)
        need(self.elites <= self.population,
             f"elites ({self.elites}) cannot exceed the population ({self.population})")
        number("seconds", self.physics.dt, MAX_SECONDS)      # at least one step
        number("energy_weight", 0.0, MAX_ENERGY_WEIGHT)
        number("fall_angle", 0.0, 180.0)
        number("mu_cross", 0.0, 1.0)
        number("mu_mut", 0.0, 1.0)
        if self.target_fitness is not None:
            number("target_fitness", -math.inf)
        if self.workers is not None:
            whole("workers", 1, 1024)
        for params in (self.terrain, self.physics, self.control):
            try:
                params.check()
            except (TypeError, ValueError) as e:
                raise SettingsError(str(e)) from None


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def terrain_seed(seed: int, generation: int, index: int) -> int:
    """The terrain of one individual in one generation, independent of how work is split."""
    return int(np.random.SeedSequence([seed, generation, index]).generate_state(1, np.uint64)[0])


# --- evaluation ------------------------------------------------------------------------------

class _Task:
    """What a worker needs to evaluate any chunk: built once per process."""

    def __init__(self, model, settings: EvolveSettings):
        self.model = model
        self.settings = settings

    def evaluate(self, genes: np.ndarray, generation: int, first: int):
        s = self.settings
        terrains = [random_terrain(s.terrain, terrain_seed(s.seed, generation, first + k))
                    for k in range(len(genes))]
        result = rollout(self.model, network_for(self.model, genes, s.hidden), terrains,
                         s.seconds, s.physics, s.control, fall_angle=s.fall_angle)
        return trial_score(self.model, result, s.seconds)


_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


class WorkerError(RuntimeError):
    """An evaluation worker failed or died (out of memory, say); str() says how. `died`: its
    process is gone, not an error of its evaluation, so the run can resume from its checkpoint."""

    def __init__(self, message: str, died: bool = False):
        super().__init__(message)
        self.died = died


def _worker_init(model, settings_dict) -> _Task:
    # Stops reach the whole process group (Ctrl-C, `timeout`, systemd), or the workers before
    # the parent (a tree kill): the parent alone handles them and ends the workers (close), as
    # its death does (_end_with). A worker a stop could end would read as one that died.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)   # see _Workers
    return _Task(model, EvolveSettings.from_dict(settings_dict))


def _worker_main(pipe, parent_ends, parent: int, model, settings_dict) -> None:
    # A forked worker holds copies of the parent's ends of the pipes made so far: closed, the
    # parent's death ends every pipe (EOF), so a waiting worker ends with it.
    for end in parent_ends:
        end.close()
    task = _worker_init(model, settings_dict)
    _end_with(parent)
    try:
        while True:
            pipe.send(_answer(task, pipe.recv()))
    except (EOFError, OSError):
        pass                # the parent is gone (killed, say): nobody wants the result


def _answer(task: _Task, job) -> tuple:
    """("done", the job's result), or ("failed", why) for an evaluation that raised (out of
    memory, say), in a worker or in the main process alike."""
    try:
        return "done", task.evaluate(*job)
    except Exception as e:
        return "failed", f"{type(e).__name__}: {e}"


def _end_with(parent: int) -> None:
    """A daemon thread that ends this worker as soon as its parent is gone (killed with -9,
    say), rather than after the chunk it is evaluating, which can take minutes. (On Windows
    getppid keeps the dead parent's id: there the worker ends at its next read of its pipe.)"""
    def watch():
        while os.getppid() == parent:
            time.sleep(0.2)
        os._exit(0)
    threading.Thread(target=watch, name="creeper-watch-parent", daemon=True).start()


def _lost(process) -> WorkerError:
    """The error for a worker whose pipe broke: it died (out of memory, or killed alone)."""
    process.join()
    return WorkerError(f"an evaluation worker died (exit code {process.exitcode})", died=True)


@contextlib.contextmanager
def _stops_held():
    """Hold SIGINT and SIGTERM back while workers are forked, and deliver them after.

    Blocked, they cannot reach a forked worker before _worker_init gives it its own handlers
    (the parent's raises Stopped: a stop in between printed a worker's traceback). Recorded by
    a handler of their own, they cannot raise in the parent between a fork and the bookkeeping
    after it either: another thread (--watch-stdin's, say) has them unblocked, and its signal
    runs the main thread's handler at any moment. A recorded stop is handled on the way out."""
    held = (signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
            if hasattr(signal, "pthread_sigmask") else None)
    main = threading.current_thread() is threading.main_thread()
    arrived = []
    handlers = {sig: signal.signal(sig, lambda signum, _: arrived.append(signum))
                for sig in _STOP_SIGNALS} if main else {}
    try:
        yield
    finally:
        if held is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        for sig in arrived[:1]:
            if callable(handlers[sig]):
                handlers[sig](sig, None)
            else:
                signal.raise_signal(sig)


class _Workers:
    """Worker processes with a pipe each. multiprocessing.Pool shares one task queue and its
    lock among its workers: a worker killed while waiting for a task (a stop signal to the
    whole process group, as `timeout`, systemd or a farm's scheduler send) took the lock with
    it, and ending the pool hung for ever. Here nothing is shared, so any of them may die."""

    def __init__(self, count: int, model, settings_dict: dict):
        context = multiprocessing.get_context(
            "fork" if sys.platform.startswith("linux") else "spawn")
        self.processes, self.pipes = [], []
        try:
            with _stops_held():
                for _ in range(count):
                    mine, theirs = context.Pipe()
                    process = context.Process(target=_worker_main, daemon=True,
                                              args=(theirs, [*self.pipes, mine], os.getpid(),
                                                    model, settings_dict))
                    process.start()
                    theirs.close()
                    self.processes.append(process)
                    self.pipes.append(mine)
        except BaseException as e:
            self.close()
            if isinstance(e, OSError) and not isinstance(e, BrokenPipeError):
                # Fork out of memory, say: not the user's input. (A closed stdout stops.)
                message = f"cannot start the evaluation workers: {e.strerror or e}"
                raise WorkerError(message) from None
            raise

    def map(self, jobs: list) -> list:
        """One job per worker, their answers (see _answer) in order."""
        for pipe, process, job in zip(self.pipes, self.processes, jobs):
            try:
                pipe.send(job)
            except OSError:
                raise _lost(process) from None
        answers = []
        for pipe, process in zip(self.pipes[:len(jobs)], self.processes):
            try:
                answers.append(pipe.recv())
            except (EOFError, OSError):
                raise _lost(process) from None
        return answers

    def close(self) -> None:
        for process in self.processes:
            if process.is_alive():
                process.kill()
        for process, pipe in zip(self.processes, self.pipes):
            process.join()
            pipe.close()
        self.processes, self.pipes = [], []


class Evaluator:
    """Fitness (eq. 14) of a population: contiguous chunks, one batched rollout per worker."""

    def __init__(self, model, settings: EvolveSettings, workers: int | None = None):
        self.task = _Task(model, settings)
        self.workers = max(1, min(workers or default_workers(), settings.population))
        self.pool = (_Workers(self.workers, model, settings.to_dict()) if self.workers > 1
                     else None)

    def evaluate(self, genes: np.ndarray, generation: int):
        """(fitness, distance, energy), each (N,)."""
        chunks = np.array_split(np.arange(len(genes)), self.workers)
        jobs = [(genes[c], generation, int(c[0])) for c in chunks if len(c)]
        if self.pool is None:
            answers = [_answer(self.task, job) for job in jobs]
        else:
            answers = self.pool.map(jobs)
        failed = [value for outcome, value in answers if outcome == "failed"]
        if failed:
            where = "worker " if self.pool is not None else ""
            raise WorkerError(f"an evaluation {where}failed: {failed[0]}")
        parts = [value for _, value in answers]
        distance = np.concatenate([p[0] for p in parts])
        energy = np.concatenate([p[1] for p in parts])
        return fitness(distance, energy, self.task.settings.energy_weight), distance, energy

    def close(self):
        if self.pool is not None:
            self.pool.close()
            self.pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# --- the state of a run ----------------------------------------------------------------------

class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed; str() says why."""


class Run:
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
    def start(cls, model, settings: EvolveSettings) -> "Run":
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
    def from_checkpoint(cls, d, model, where: str = "checkpoint") -> "Run":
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
            check_model(info, model, what="checkpoint", strict=True)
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


def load_checkpoint(path, model) -> Run:
    try:
        d = read_json(path, "checkpoint")
    except JsonFileError as e:
        raise CheckpointError(str(e)) from None
    return Run.from_checkpoint(d, model, where=os.fspath(path))


CHECKPOINT_FILE = "checkpoint.json"
"""The file of a run folder that Resume reads."""
OUTPUTS = ("history.json", "best.json", "fitness.png", CHECKPOINT_FILE)
"""The files write_outputs writes into a run folder, in that order."""


def write_outputs(run: Run, out: str) -> None:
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


def evolve(run: Run, out: str | None = None, workers: int | None = None, report=None,
           stop: StopSignal | None = None) -> Run:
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
            "population": s.population, "out": out, "model": run.model.name})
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


# --- the command line ------------------------------------------------------------------------

_OPTIONS = (
    # flag, settings field, type, help
    ("--population", "population", int, "individuals per generation (default 50)"),
    ("--generations", "generations", int, "generations to run (default 100)"),
    ("--seconds", "seconds", float, "simulated seconds per individual (default 30)"),
    ("--seed", "seed", int, "seed of the run (default 0)"),
    ("--hidden", "hidden", int, f"hidden neurons (default {DEFAULT_HIDDEN})"),
    ("--energy-weight", "energy_weight", float,
     f"w_e of eq. 14 (default {DEFAULT_ENERGY_WEIGHT})"),
    ("--fall-angle", "fall_angle", float,
     f"degrees a body may turn from its drawn pose before it has fallen and its trial stops "
     f"counting; so has one whose upper half touches the ground (default "
     f"{DEFAULT_FALL_ANGLE:g}; 0 = no fall rule)"),
    ("--mutation", "mu_mut", float, "per-weight mutation probability (default 0.1)"),
    ("--crossover", "mu_cross", float, "per-weight crossover switch probability (default 0.001)"),
    ("--elites", "elites", int, "best individuals kept unchanged (default 3)"),
    ("--target-fitness", "target_fitness", float, "stop once the best reaches this fitness"),
)
_GROUP_OPTIONS = (
    # flag, settings group, field, type, help
    ("--bump-height", "terrain", "bump_height", float, "metres, typical height of terrain bumps"),
    ("--bump-length", "terrain", "bump_length", float, "metres between terrain bumps"),
    ("--roughness", "terrain", "roughness", float, "0-1, share of small-scale terrain detail"),
    ("--slope", "terrain", "slope", float, "degrees, overall incline (uphill positive)"),
    ("--gravity", "physics", "gravity", float, "m/s², magnitude (default 9.81)"),
    ("--drag", "physics", "drag", float, "1/s (0 = off; default 0.1)"),
    ("--self-collision", "physics", "self_collision", bool,
     "also collide points with the body's own lines (default off)"),
)


def add_evolve_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of `evolve` (DESIGN.md §4); defaults are None so that --resume can tell
    which settings were given."""
    parser.add_argument("model", metavar="MODEL", help="model text file")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    for flag, dest, kind, text in _OPTIONS:
        parser.add_argument(flag, dest=dest, type=kind, default=None, help=text)
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: every core); never changes the result")
    for flag, _, dest, kind, text in _GROUP_OPTIONS:
        if kind is bool:
            parser.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction,
                                default=None, help=text)
        else:
            parser.add_argument(flag, dest=dest, type=kind, default=None, help=text)
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in DIR from its checkpoint")
    parser.add_argument("--overwrite", action="store_true",
                        help="start afresh even if DIR holds a run")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object per line on stdout")
    parser.add_argument("--watch-stdin", action="store_true",
                        help="stop (as on SIGTERM) when stdin closes: the parent has gone")


def _given(args) -> tuple[dict, dict]:
    """Settings named on the command line: EvolveSettings fields, and per group of settings
    ("terrain", "physics") the fields of that group."""
    given = {dest: getattr(args, dest) for _, dest, _, _ in _OPTIONS
             if getattr(args, dest, None) is not None}
    if getattr(args, "workers", None) is not None:
        given["workers"] = args.workers
    groups = {}
    for _, group, dest, _, _ in _GROUP_OPTIONS:
        if getattr(args, dest, None) is not None:
            groups.setdefault(group, {})[dest] = getattr(args, dest)
    return given, groups


def _settings_from_args(args) -> EvolveSettings:
    given, groups = _given(args)
    settings = EvolveSettings(**given)
    for group, values in groups.items():
        params = getattr(settings, group)
        try:
            setattr(settings, group, type(params).from_dict({**params.to_dict(), **values}))
        except ValueError as e:
            raise SettingsError(str(e)) from None
    settings.check()
    return settings


class _FlagParser(argparse.ArgumentParser):
    def error(self, message):
        raise SettingsError(message)


def _parse_flags(flags: list[str]):
    parser = _FlagParser(add_help=False)
    add_evolve_arguments(parser)
    return parser.parse_args(["MODEL", "--out", "DIR", *flags])


def check_ground(model: Model, settings: EvolveSettings, near: str = "x = 0") -> None:
    """TerrainError unless the random terrain of `settings` (every seed's spans the same x)
    reaches under the whole creature as drawn; `near` says where to draw it instead."""
    ground = random_terrain(settings.terrain, 0)
    check_under(Terrain(ground.points, source="the random terrain"), model,
                f"draw it near {near}, where every trial's terrain starts level")


def settings_from_flags(flags: list[str]) -> EvolveSettings:
    """The settings a new run of `evolve` with these options would have, checked as the command
    checks them: a program that starts the command can refuse bad ones before it starts it.
    SettingsError names the first bad one."""
    return _settings_from_args(_parse_flags(flags))


def check_resume(path, model: Model, flags: list[str]) -> Run:
    """The run in the checkpoint at `path` as `evolve --resume` with these options would go on
    with it; or, as it would, CheckpointError for the checkpoint and SettingsError naming a
    setting the run was not made with."""
    run = load_checkpoint(path, model)
    _resume_settings(run, _parse_flags(flags), path)
    return run


class ResumeMismatch(SettingsError):
    """An option a resume cannot change, given another value than the run's: `option` is its
    flag, `made` the run's value, `given` the other."""

    def __init__(self, message, option, made, given):
        super().__init__(message)
        self.option, self.made, self.given = option, made, given


def _resume_settings(run: Run, args, path) -> None:
    """Apply the options a resume may change; refuse the ones that would make another run."""
    given, groups = _given(args)
    current = run.settings.to_dict()
    flags = {dest: flag for flag, dest, *_ in _OPTIONS}
    flags.update((dest, flag) for flag, _, dest, *_ in _GROUP_OPTIONS)
    for name, value, made, what in (
            *((n, v, current[n], n) for n, v in given.items() if n not in EvolveSettings.RESUMABLE),
            *((n, v, current[group][n], f"{group} {n}") for group, values in groups.items()
              for n, v in values.items())):
        if value != made:
            raise ResumeMismatch(f"{path} was made with {what} {made!r}; cannot resume with "
                                 f"{value!r}: resume with the run's own, or start a new run",
                                 flags[name], made, value)
    for name in EvolveSettings.RESUMABLE:
        if name in given:
            setattr(run.settings, name, given[name])
    run.settings.check()


class _Output:
    def __init__(self, as_json: bool):
        self.as_json = as_json

    def event(self, event: dict) -> None:
        if self.as_json:
            print(json.dumps(event), flush=True)
        elif event["event"] == "generation":
            print(f"generation {event['generation']}/{event['generations']}  "
                  f"best {event['best']:.3f}  mean {event['mean']:.3f}  "
                  f"elapsed {_clock(event['elapsed'])}  eta {_clock(event['eta'])}", flush=True)
        elif event["event"] == "start":
            print(f"evolving {event['model']}: population {event['population']}, from generation "
                  f"{event['generation']} to {event['generations']}, into {event['out']}",
                  flush=True)
        elif event["event"] == "done" and event["best"] is None:
            print(f"done after {event['generation']} generations: nothing evolved yet",
                  flush=True)
        elif event["event"] == "done":
            print(f"done after {event['generation']} generations, best fitness "
                  f"{event['best']:.3f}: {os.path.join(event['out'], 'best.json')}", flush=True)
        elif event["event"] == "stopped":
            print(f"stopped after {event['generation']} generations; resume with --resume",
                  file=sys.stderr, flush=True)

    def error(self, message: str) -> None:
        print(f"error: {message}", file=sys.stderr, flush=True)
        if self.as_json:
            from .cli import print_error_event
            print_error_event(message)


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


def _watch_stdin() -> None:
    """A daemon thread: when stdin reaches EOF the parent is gone, so stop as on SIGTERM."""
    def watch():
        # os.read, not sys.stdin: a thread blocked inside a buffered reader holds its lock, and a
        # worker forked meanwhile would deadlock closing its copy of stdin.
        try:
            fd = sys.stdin.fileno()
            while os.read(fd, 4096):
                pass
        except (OSError, ValueError, AttributeError):
            pass
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="creeper-watch-stdin", daemon=True).start()


def run_evolve_command(args) -> int:
    """`python -m creeper_addon evolve …`: 0 done, 2 bad input, 130 stopped."""
    output = _Output(bool(getattr(args, "json", False)))
    stop = StopSignal()
    stop.install()
    out = args.out
    path = os.path.join(out, CHECKPOINT_FILE)
    run = None
    try:
        model, warnings = read_model(args.model)
        for w in warnings:
            print(w, file=sys.stderr)
        if args.resume:
            if not os.path.exists(path):
                raise SettingsError(f"{path} does not exist: nothing to resume")
            run = load_checkpoint(path, model)
            _resume_settings(run, args, path)
        else:
            if os.path.exists(path) and not args.overwrite:
                raise SettingsError(f"{out} already holds a run; pass --resume to continue it "
                                    "or --overwrite to start afresh")
            run = Run.start(model, _settings_from_args(args))
        check_ground(model, run.settings)
        if os.path.exists(out) and not os.path.isdir(out):
            raise SettingsError(f"--out {out} is a file, not a folder")
        if args.watch_stdin:
            _watch_stdin()
        evolve(run, out, report=output.event, stop=stop)
    except Stopped:
        output.event({"event": "stopped", "generation": run.generation if run else 0})
        return 130
    except (ModelError, SettingsError, CheckpointError, TerrainError, GenomeError) as e:
        output.error(str(e))
        return 2
    except BrokenPipeError:
        raise               # stdout's reader went away: the command line stops quietly
    except OSError as e:
        output.error(f"{getattr(e, 'filename', None) or out}: {e.strerror or e}")
        return 2
    except WorkerError as e:
        output.error(f"{e}; the run can resume from its checkpoint" if e.died else str(e))
        return 1
    best = run.best
    output.event({"event": "done", "generation": run.generation,
                  "best": None if best is None else best["fitness"], "out": out})
    return 0


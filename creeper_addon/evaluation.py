"""Fitness (eq. 14) of a population, evaluated in contiguous chunks on worker processes: one
batched rollout per worker on numpy, whose rollouts share each step's work; on the compiled
backend, which runs one individual after another, chunks of shrinking size handed to whichever
worker is free, so that no worker waits long for another's last chunk.

Each individual's terrain comes from (seed, generation, index) alone (terrain_seed), and no
rollout depends on the others in its chunk, so the result depends neither on the number of
workers nor on the chunks.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import threading
import time

import numpy as np

from . import backend
from .controller import network_for
from .settings import EvolveSettings
from .simulate import trial_measures, trial_score
from .style import styled_fitness
from .terrain import random_terrain


def default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def terrain_seed(seed: int, generation: int, index: int) -> int:
    """The terrain of one individual in one generation, independent of how work is split."""
    return int(np.random.SeedSequence([seed, generation, index]).generate_state(1, np.uint64)[0])


class _Task:
    """What a worker needs to evaluate any chunk: built once per process."""

    def __init__(self, model, settings: EvolveSettings):
        self.model = model
        self.settings = settings

    def evaluate(self, genes: np.ndarray, generation: int, first: int):
        s = self.settings
        terrains = [random_terrain(s.terrain, terrain_seed(s.seed, generation, first + k))
                    for k in range(len(genes))]
        network = network_for(self.model, genes, s.hidden, s.pairs)
        result = backend.rollout(self.model, network, terrains, s.seconds, s.physics, s.control,
                                 fall_angle=s.fall_angle, end_at_fall=True, backend=s.backend)
        return (*trial_score(self.model, result, s.seconds),
                trial_measures(self.model, result, s.seconds))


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
        self._jobs = None
        """The jobs submitted and not yet collected; of them, the next to hand out, the answers
        so far, which job each busy worker has, a lost worker and whether one failed."""
        self._next, self._answers, self._busy, self._lost, self._failed = 0, [], {}, None, False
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

    def submit(self, jobs: list) -> None:
        """Start on `jobs`, one per free worker and the next to each as it answers (collect).
        A worker lost on the way is reported by collect."""
        if self._jobs is not None:
            raise RuntimeError("the workers' last jobs have not been collected")
        self._jobs, self._next, self._answers = jobs, 0, [None] * len(jobs)
        self._busy, self._lost, self._failed = {}, None, False
        for k in range(min(len(jobs), len(self.pipes))):
            self._hand_out(k)

    def _hand_out(self, worker: int) -> None:
        if self._next == len(self._jobs) or self._lost is not None or self._failed:
            return
        try:
            self.pipes[worker].send(self._jobs[self._next])
        except OSError:
            self._lost = worker
            return
        self._busy[worker] = self._next
        self._next += 1

    def collect(self) -> list:
        """The submitted jobs' answers (see _answer) in order. After a failed one no more jobs
        are handed out: only those under way are waited for."""
        try:
            while self._busy and self._lost is None:
                ready = multiprocessing.connection.wait([self.pipes[w] for w in self._busy])
                for worker in [w for w in self._busy if self.pipes[w] in ready]:
                    try:
                        answer = self.pipes[worker].recv()
                    except (EOFError, OSError):
                        self._lost = worker
                        break
                    self._answers[self._busy.pop(worker)] = answer
                    self._failed = self._failed or answer[0] == "failed"
                    self._hand_out(worker)
            if self._lost is not None:
                raise _lost(self.processes[self._lost])
            return [a for a in self._answers if a is not None] if self._failed else self._answers
        finally:
            self._jobs = None

    def close(self) -> None:
        for process in self.processes:
            if process.is_alive():
                process.kill()
        for process, pipe in zip(self.processes, self.pipes):
            process.join()
            pipe.close()
        self.processes, self.pipes = [], []


def scored(task: _Task, parts: list):
    """(fitness, distance, energy, measures) of a population from its chunks' answers (see
    _answer), in order: each (N,), measures a dict of (N,) arrays (simulate.trial_measures);
    the fitness is eq. 14 with the run's style terms."""
    distance = np.concatenate([p[0] for p in parts])
    energy = np.concatenate([p[1] for p in parts])
    measures = {k: None if parts[0][2][k] is None else np.concatenate([p[2][k] for p in parts])
                for k in parts[0][2]}
    s = task.settings
    score = styled_fitness(distance, energy, measures, s.energy_weight, s.style, s.seconds,
                           task.model.body_length)
    return score, distance, energy, measures


def chunks(n: int, workers: int, compiled: bool) -> list[np.ndarray]:
    """The contiguous chunks, in order, that a population of `n` is evaluated in: one per worker
    on numpy; on the compiled backend guided ones, each 1/workers of those left (at least
    MIN_CHUNK, or less where that would leave workers without one): the first as large as one
    chunk per worker would be, the last few short, so a worker slowed by other programs leaves
    its share of them to the others."""
    if not compiled or workers == 1:
        return [c for c in np.array_split(np.arange(n), workers) if len(c)]
    smallest = min(MIN_CHUNK, math.ceil(n / workers))
    sizes, left = [], n
    while left:
        sizes.append(min(left, max(smallest, math.ceil(left / workers))))
        left -= sizes[-1]
    return np.split(np.arange(n), np.cumsum(sizes)[:-1])


MIN_CHUNK = 4
"""Individuals: a rollout call costs about 1.2 ms besides its individuals (its plan, its
terrains' tables, a message each way), a third of a walking biped's 30 s trial, and a worker
waits little for another's chunk this short. Replayed on the measured per-individual times of
the paper-scale run, smaller or more chunks cost more than they balance (docs/benchmarks.md,
Paper scale)."""


class Evaluator:
    """Fitness (eq. 14) of a population: contiguous chunks, evaluated on worker processes (see
    chunks), or in this process with one worker."""

    def __init__(self, model, settings: EvolveSettings, workers: int | None = None):
        self.task = _Task(model, settings)
        self.workers = max(1, min(workers or default_workers(), settings.population))
        # Asked before the workers fork, which then hold numba imported.
        self.compiled = settings.backend != "numpy" and backend.numba_available()
        self.pool = (_Workers(self.workers, model, settings.to_dict()) if self.workers > 1
                     else None)
        self.where = (f"{self.workers} worker processes on this machine" if self.pool
                      else "this process")
        """Where the generations go, for the start event."""
        self._submitted = None

    def evaluate(self, genes: np.ndarray, generation: int):
        """(fitness, distance, energy), each (N,)."""
        return self.evaluate_trials(genes, generation)[:3]

    def evaluate_trials(self, genes: np.ndarray, generation: int):
        """(fitness, distance, energy, measures): each (N,), measures a dict of (N,) arrays
        (simulate.trial_measures); the fitness is eq. 14 with the run's style terms."""
        self.submit(genes, generation)
        return self.collect()

    def submit(self, genes: np.ndarray, generation: int) -> None:
        """Start evaluating `genes` as generation `generation`: the workers go on while this
        process does something else (writes the last generation's files, say); collect gives the
        result, as evaluate_trials would, and reports what went wrong."""
        jobs = [(genes[c], generation, int(c[0]))
                for c in chunks(len(genes), self.workers, self.compiled)]
        if self.pool is None:
            self._submitted = jobs          # evaluated in this process, by collect
        else:
            self.pool.submit(jobs)

    def collect(self):
        """(fitness, distance, energy, measures) of the generation last submitted."""
        if self.pool is None:
            jobs, self._submitted = self._submitted, None
            answers = [_answer(self.task, job) for job in jobs]
        else:
            answers = self.pool.collect()
        failed = [value for outcome, value in answers if outcome == "failed"]
        if failed:
            where = "worker " if self.pool is not None else ""
            raise WorkerError(f"an evaluation {where}failed: {failed[0]}")
        return scored(self.task, [value for _, value in answers])

    def close(self):
        if self.pool is not None:
            self.pool.close()
            self.pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

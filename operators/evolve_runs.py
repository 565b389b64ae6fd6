"""The live evolutions: each runs the engine's own command line (`evolve --json --watch-stdin`)
in a child process started with Blender's Python (evolve_process), and its events are applied to
its creature: after every generation the creature's properties get the best genome and the
history, so they are saved with the .blend; the checkpoint stays in the run folder for Resume.
Runs go on outside Blender's undo steps and file loads: the handlers here keep what they wrote.
"""

from __future__ import annotations

import atexit
import os

import bpy

from ..creeper_addon import model as engine_model
from ..creeper_addon.backend import compiling_message
from ..creeper_addon.evolve import CHECKPOINT_FILE
from ..creeper_addon.exit_codes import EXIT_STOPPED
from ..creeper_addon.fileio import json_text
from ..creeper_addon.runresults import RunReadError, folder_results
from . import graph
from .evolve_process import EvolveProcess
from .run_setup import (ENGINE_PARENT, MODEL_FILE, Evaluation, evolve_args, numba_cache_dir,
                        wheels_site_packages)


class LiveRun:
    """A live evolution of one object, with the latest numbers for the status bar."""

    def __init__(self, obj, process: EvolveProcess, run_dir: str, evaluation: Evaluation):
        self.destination = evaluation.destination
        self.remote = evaluation.remote
        self.evaluation = ""
        """Where the engine says the generations go, from its start event."""
        self.object_uid = obj.session_uid
        self.object_name = obj.name
        self.process = process
        self.run_dir = run_dir
        self.generation = obj.creeper.generation
        self.generations = obj.creeper.generations_total
        self.best = obj.creeper.best
        self.eta = 0.0
        self.error = ""
        self.compiling = ""
        """While the engine compiles its kernel before the first generation, what to show."""

    def find_object(self):
        for obj in bpy.data.objects:
            if obj.session_uid == self.object_uid:
                return obj
        return None


_runs: dict[int, LiveRun] = {}

SUMMARY_STATE = ("champion_speed", "champion_body_speed", "champion_tilt", "fell_share",
                 "unphysical_share", "backwards_share", "diagnosis")
"""The Object.creeper properties of a generation's summary (see apply_summary)."""
RUN_STATE = ("run_dir", "loaded_from", "status", "message", "generation", "generations_total",
             "best", "mean", "elapsed", "eta", "best_genome", "history", "best_ever",
             "best_ever_generation", "best_ever_genome", *SUMMARY_STATE)
"""The Object.creeper properties a run writes. It writes them from a timer, outside Blender's
undo steps, so an undo would put back older ones: see _on_undo_redo."""

_written: dict[int, dict] = {}
"""Object session_uid -> its run state as a run last wrote it (undo keeps session_uid)."""


def _remember(obj) -> None:
    _written[obj.session_uid] = {name: getattr(obj.creeper, name) for name in RUN_STATE}


def active_runs() -> list[LiveRun]:
    return list(_runs.values())


def run_of(obj) -> LiveRun | None:
    return _runs.get(obj.session_uid)


def start_run(obj, model, run_dir: str, resume: bool = False,
              evaluation: Evaluation | None = None) -> LiveRun:
    """Write the model into a new run's folder (a resumed run goes on with the one its folder
    has) and start the engine on it, evaluated as `evaluation` says (default: the preferences');
    the object's state says RUNNING from here on. Raises OSError if the file or the process
    cannot be made, ValueError for preferences that cannot work. The settings are the caller's
    to check."""
    settings = obj.creeper
    evaluation = evaluation or Evaluation()
    model_path = os.path.join(run_dir, MODEL_FILE)
    if not resume:
        engine_model.write_model(model, model_path)
    # The wheels Blender installed fit its own Python only: a chosen Evolution Python has its own.
    process = EvolveProcess(evolve_args(model_path, run_dir, settings, resume, evaluation),
                            ENGINE_PARENT, evaluation.python,
                            {"NUMBA_CACHE_DIR": numba_cache_dir()},
                            None if evaluation.python else wheels_site_packages())
    settings.run_dir = run_dir
    settings.loaded_from = ""
    settings.status = 'RUNNING'
    settings.message = ""
    if not resume:
        # The best genome, history and graph of the creature's previous run stay until this
        # run's first generation replaces them: Bake works meanwhile, and a run that fails at
        # its start takes nothing away.
        settings.generation = 0
        settings.best = settings.mean = settings.elapsed = settings.eta = 0.0
        apply_summary(settings, None)
    settings.generations_total = settings.generations
    run = _runs[obj.session_uid] = LiveRun(obj, process, run_dir, evaluation)
    _remember(obj)
    return run


def pump(run: LiveRun, timeout: float = 0.0) -> bool:
    """Apply the run's events that have arrived (waiting up to `timeout` for the first one);
    True while the run goes on. timeout 0 never blocks: the modal operator's poll."""
    if run.process.stop_requested_at is None and run.find_object() is None:
        run.process.stop()  # the creature was deleted: nothing to evolve for
    run.process.kill_if_overdue()
    events = run.process.events(timeout)
    for event in events:
        _apply(run, event)
    if events:
        obj = run.find_object()
        if obj is not None:
            if run.generation and _runs.get(run.object_uid) is run:
                _load_results(obj, run.run_dir)   # once for all the events that came
                run.generation, run.best = obj.creeper.generation, obj.creeper.best
            _remember(obj)
        redraw_all()
    return _runs.get(run.object_uid) is run


def _apply(run: LiveRun, event: dict) -> None:
    """One event from the child into the object's saved state (shared by both modes)."""
    kind = event.get("event")
    if kind == "error":
        run.error = str(event.get("message", ""))
    compiling = compiling_message(event.get("about_s")) if kind == "compiling" else ""
    run.compiling = compiling.capitalize()
    if compiling and bpy.app.background:
        print(f"Creeper {run.object_name}: {compiling}", flush=True)
    obj = run.find_object()
    if kind == "exit":
        _runs.pop(run.object_uid, None)
        if obj is not None:
            _load_results(obj, run.run_dir)   # killed after a checkpoint, before its event
            _finish(run, obj.creeper, event)
        return
    if obj is None:
        return
    settings = obj.creeper
    if kind in ("start", "generation"):
        # A resumed run starts where its checkpoint is, which may be ahead of the saved file.
        if kind == "start":
            settings.status = 'RUNNING'
            run.evaluation = str(event.get("evaluation", ""))
            settings.ran_on = str(event.get("backend", ""))
        run.generation = settings.generation = int(event.get("generation", run.generation))
        run.generations = settings.generations_total = int(event.get("generations",
                                                                     run.generations))
        settings.elapsed = float(event.get("elapsed", 0.0))
        run.eta = settings.eta = float(event.get("eta", 0.0))
        run.best = float(event.get("best", run.best))
        if kind == "generation":
            apply_summary(settings, event)
        if kind == "generation" and bpy.app.background:
            # blender -b: a line per generation, as `evolve` prints in a terminal.
            print(f"Creeper {run.object_name}: generation {run.generation}/{run.generations}, "
                  f"best fitness {run.best:.3f}", flush=True)
    elif kind == "done":
        settings.status = 'DONE'
    elif kind == "stopped":
        settings.status = 'STOPPED'


def _load_results(obj, run_dir: str):
    """The results of the run folder's checkpoint into the object, once it has some (see
    show_results). The folder can be ahead of the object (a resumed run, a run killed before its
    last event, a file saved mid-run), and its checkpoint is where Resume goes on from. Returns
    the folder's RunResults, None if there were none to load."""
    if not run_dir or not os.path.isfile(os.path.join(run_dir, CHECKPOINT_FILE)):
        return None
    try:
        model, _ = engine_model.read_model(os.path.join(run_dir, MODEL_FILE))
        results = folder_results(run_dir, model)
    except (engine_model.ModelError, RunReadError):
        return None     # Resume says what is wrong with the folder
    if results is None:
        return None     # a new run keeps the previous gait until its first generation
    show_results(obj, results)
    return results


def show_results(obj, results) -> None:
    """A run's results (runresults.RunResults) as the creature's: its best genome, history and
    graph, and the generation, best and mean from that history (a genome alone: its own)."""
    settings = obj.creeper
    settings.best_genome = json_text(results.genome.to_dict())
    settings.history = json_text(results.history) if results.history is not None else ""
    settings.generation = results.generations_done
    fitness = results.fitness
    if fitness:
        settings.best = float(fitness[-1].max())
        settings.mean = float(fitness[-1].mean())
        graph.update_graph(obj, fitness)
        apply_summary(settings, (results.history.get("summary") or [None])[-1])
    else:
        settings.best = results.genome.fitness or 0.0
        settings.mean = 0.0
        settings.graph = None
    ever = results.best_ever
    settings.best_ever_genome = json_text(ever.to_dict()) if ever is not None else ""
    settings.best_ever = (ever.fitness or 0.0) if ever is not None else 0.0
    settings.best_ever_generation = ever.generation if ever is not None else 0


def forget(obj) -> None:
    """Forget what a run last wrote into `obj`: a user's edit has replaced it (Load Run), and
    undoing that edit may put back what was there before."""
    _written.pop(obj.session_uid, None)


def apply_summary(settings, summary: dict | None) -> None:
    """A generation's summary (an event's or history.json's, docs/formats.md) into the object's
    properties: the champion's speed and tilt, the shares that fell, broke the physics or went
    backwards, and why no one scored (empty if someone did). None (a run from before the
    summaries) clears them."""
    summary = summary or {}
    champion = summary.get("champion") or {}
    settings.champion_speed = champion.get("speed") or 0.0
    settings.champion_body_speed = champion.get("body_speed") or 0.0
    settings.champion_tilt = champion.get("tilt") or 0.0
    fell = summary.get("fell")
    settings.fell_share = -1.0 if fell is None else fell
    settings.unphysical_share = summary.get("unphysical") or 0.0
    settings.backwards_share = summary.get("backwards") or 0.0
    settings.diagnosis = summary.get("diagnosis") or ""


def _done_message(settings) -> str:
    return f"Done: {settings.generation} generations, best fitness {settings.best:.3f}"


def _finish(run: LiveRun, settings, event: dict) -> None:
    code = event["returncode"]
    if code == 0:
        settings.status = 'DONE'
        settings.message = _done_message(settings)
    elif code == EXIT_STOPPED or run.process.stop_requested_at is not None and not run.error:
        settings.status = 'STOPPED'
        settings.message = f"Stopped after generation {settings.generation}"
    else:
        tail = event.get("stderr", "").strip().splitlines()
        reason = run.error or (tail[-1] if tail else "no message")
        settings.status = 'ERROR'
        settings.message = f"Evolution failed (exit code {code}): {reason}"


def redraw_all() -> None:
    wm = bpy.context.window_manager
    for window in wm.windows if wm else ():
        for area in window.screen.areas:
            if area.type in {'VIEW_3D', 'STATUSBAR', 'IMAGE_EDITOR', 'PROPERTIES'}:
                area.tag_redraw()


def end_run(run: LiveRun) -> None:
    """Stop `run` and wait for its checkpoint, if it is still its creature's run (Blender ends
    the modal operator itself when a file is loaded or it quits)."""
    if _runs.get(run.object_uid) is run:
        run.process.stop_and_wait()
        _runs.pop(run.object_uid, None)


def stop_all() -> None:
    """End every run and wait for the checkpoints (quitting, loading a file, disabling)."""
    for run in active_runs():
        run.process.stop_and_wait()
    _runs.clear()


@bpy.app.handlers.persistent
def _on_load_pre(*_args):
    stop_all()
    _written.clear()


@bpy.app.handlers.persistent
def _on_undo_redo(*_args):
    """Undo and redo put the scene back as it was at a step, runs and their results included;
    but the runs went on outside it. Put back what they wrote last, so that Ctrl+Z takes back
    the user's edit and never a run's progress or its results."""
    for obj in bpy.data.objects:
        written = _written.get(obj.session_uid)
        settings = getattr(obj, "creeper", None)
        if written is None or settings is None:
            continue
        changed = [name for name, value in written.items() if getattr(settings, name) != value]
        for name in changed:
            setattr(settings, name, written[name])
        if changed:
            graph.update_graph(obj, graph.history_fitness(settings))
        _mark_interrupted(obj)      # a creature deleted during its run and brought back


def _mark_interrupted(obj) -> None:
    """A creature that says RUNNING with no run of ours: that process is gone, finished if its
    checkpoint says so (a file saved mid-run, reopened after the run ended), else interrupted."""
    settings = obj.creeper
    if settings.status == 'RUNNING' and run_of(obj) is None:
        asked = settings.generations_total
        results = _load_results(obj, settings.run_dir)
        # The folder may know of more generations (resumed further elsewhere) or of fewer (a
        # resume for more, cut off before its first write: not done).
        total = asked if results is None else results.settings.generations
        settings.generations_total = max(asked, total)
        if results is not None and results.finished and asked <= total:
            settings.status = 'DONE'
            settings.message = _done_message(settings)
        else:
            settings.status = 'INTERRUPTED'
            settings.message = f"Interrupted after generation {settings.generation}"


@bpy.app.handlers.persistent
def _on_load_post(*_args):
    # A file saved during a run says RUNNING; that process is gone.
    for obj in bpy.data.objects:
        _mark_interrupted(obj)


CLASSES = ()

_HANDLERS = (("load_pre", _on_load_pre), ("load_post", _on_load_post),
             ("undo_post", _on_undo_redo), ("redo_post", _on_undo_redo))


def register_properties():
    for kind, handler in _HANDLERS:
        getattr(bpy.app.handlers, kind).append(handler)
    atexit.register(stop_all)


def unregister_properties():
    stop_all()
    _written.clear()
    atexit.unregister(stop_all)
    for kind, handler in reversed(_HANDLERS):
        handlers = getattr(bpy.app.handlers, kind)
        if handler in handlers:
            handlers.remove(handler)

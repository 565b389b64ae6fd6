"""Evolve a gait in the background: `creeper.evolve` (also Resume) and `creeper.evolve_stop`.

The engine's own command line (`evolve --json --watch-stdin`) runs in a child process started with
Blender's Python. In a window a modal operator polls its output on a timer and never blocks; in
background mode (`blender -b`, the bpy module) the same operator waits on the same reader until the
run ends. After every generation the creature's properties get the best genome and the history, so
they are saved with the .blend; the checkpoint stays in the run folder for Resume.
"""

from __future__ import annotations

import atexit
import dataclasses
import datetime
import errno
import os
import re
import secrets

import bpy
import numpy as np

from ..creeper_addon import model as engine_model
from ..creeper_addon.cmd_evolve import ResumeMismatch, check_resume, settings_from_flags
from ..creeper_addon.evolve import CHECKPOINT_FILE, CheckpointError, check_ground, load_checkpoint
from ..creeper_addon.settings import EvolveSettings, SettingsError
from ..creeper_addon.fileio import json_text
from ..creeper_addon.genome import model_hash
from ..creeper_addon.terrain import TerrainError
from . import graph, mesh_model
from .bake import creature_poll
from .evolve_process import EvolveProcess

ADDON_PACKAGE = __package__.rpartition(".")[0]
ENGINE_PARENT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MODEL_FILE = "model.txt"
TIMER_SECONDS = 0.25

# Settings passed to `evolve` as flags, in panel order: property name -> command-line flag.
SETTINGS_FLAGS = {
    "population": "--population", "generations": "--generations", "seconds": "--seconds",
    "energy_weight": "--energy-weight", "fall_angle": "--fall-angle",
    "bump_height": "--bump-height",
    "bump_length": "--bump-length", "roughness": "--roughness", "slope": "--slope",
    "gravity": "--gravity", "drag": "--drag", "self_collision": "--self-collision",
    "mutation": "--mutation", "crossover": "--crossover", "elites": "--elites",
    "hidden": "--hidden", "seed": "--seed", "workers": "--workers",
}

PRESETS = {
    'PAPER': ("Paper", "The paper's settings: 50 individuals, 30 s per trial", {}),
    'QUICK': ("Quick Look", "A small, short run to see whether a design can move at all",
              {"population": 20, "generations": 20, "seconds": 10.0}),
    'LONG': ("Long Run", "A large population over many generations, for a final gait",
             {"population": 100, "generations": 300}),
}


# Module functions, not methods: bpy 4.2 as a Python module crashes at interpreter exit when a
# registered PropertyGroup class carries Python methods.
def settings_flags(settings, resume=False) -> list[str]:
    """The settings as `evolve` command-line flags. A resumed run keeps the settings it was made
    with, except those that do not change what a generation computes."""
    out = []
    for name, flag in SETTINGS_FLAGS.items():
        value = getattr(settings, name)
        if (resume and name not in EvolveSettings.RESUMABLE) or (name == "workers" and value == 0):
            continue
        if isinstance(value, bool):
            out.append(flag if value else flag.replace("--", "--no-", 1))
        else:
            # A float property holds 32 bits: pass the shortest decimal it reads back as, the
            # number shown and typed (0.1), not the float32's exact value (0.10000000149011612).
            out += [flag, str(np.float32(value)) if isinstance(value, float) else repr(value)]
    return out


def apply_preset(settings, key: str) -> None:
    values = PRESETS[key][2]
    for name in SETTINGS_FLAGS:
        if name in ("seed", "workers"):
            continue
        default = settings.bl_rna.properties[name].default
        setattr(settings, name, values.get(name, default))


def runs_root() -> str:
    """Where run folders go: the Runs Folder of the add-on's preferences, else the extension's
    user folder, or (when loaded as a plain add-on or module, which has no such folder)
    Blender's user data folder. OSError if the chosen folder cannot be had."""
    addon = bpy.context.preferences.addons.get(ADDON_PACKAGE)
    chosen = addon.preferences.runs_folder if addon and addon.preferences else ""
    if chosen:
        if chosen.startswith("//"):
            raise OSError(errno.EINVAL, "a Runs Folder serves every .blend, so it cannot be "
                                        "relative to one", chosen)
        path = os.path.abspath(os.path.expanduser(chosen))
        os.makedirs(path, exist_ok=True)
        return path
    try:
        return bpy.utils.extension_path_user(ADDON_PACKAGE, path="runs", create=True)
    except ValueError:
        return bpy.utils.user_resource('DATAFILES', path=os.path.join("creeper", "runs"),
                                       create=True)


class Run:
    """A live evolution of one object, with the latest numbers for the status bar."""

    def __init__(self, obj, process: EvolveProcess, run_dir: str):
        self.object_uid = obj.session_uid
        self.object_name = obj.name
        self.process = process
        self.run_dir = run_dir
        self.generation = obj.creeper.generation
        self.generations = obj.creeper.generations_total
        self.best = obj.creeper.best
        self.eta = 0.0
        self.error = ""

    def find_object(self):
        for obj in bpy.data.objects:
            if obj.session_uid == self.object_uid:
                return obj
        return None


_runs: dict[int, Run] = {}

RUN_STATE = ("run_dir", "status", "message", "generation", "generations_total", "best", "mean",
             "elapsed", "eta", "best_genome", "history")
"""The Object.creeper properties a run writes. It writes them from a timer, outside Blender's
undo steps, so an undo would put back older ones: see _on_undo_redo."""

_written: dict[int, dict] = {}
"""Object session_uid -> its run state as a run last wrote it (undo keeps session_uid)."""


def _remember(obj) -> None:
    _written[obj.session_uid] = {name: getattr(obj.creeper, name) for name in RUN_STATE}


def active_runs() -> list[Run]:
    return list(_runs.values())


def run_of(obj) -> Run | None:
    return _runs.get(obj.session_uid)


def _shown(value) -> str:
    if isinstance(value, bool):
        return "on" if value else "off"
    return f"{value:g}" if isinstance(value, float) else str(value)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_")[:40] or "creature"


def new_run_dir(obj) -> str:
    """A new, empty run folder named after the object and the time (OSError if impossible)."""
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = os.path.join(runs_root(), f"{_slug(obj.name)}-{stamp}-{secrets.token_hex(3)}")
    os.makedirs(path)
    return path


def evolve_args(model_path: str, run_dir: str, settings, resume: bool = False) -> list[str]:
    """The engine command line for a run of `settings` (an Object.creeper)."""
    return ["evolve", model_path, "--out", run_dir, "--json", "--watch-stdin",
            *settings_flags(settings, resume), *(["--resume"] if resume else [])]


def start_run(obj, model, run_dir: str, resume: bool = False) -> Run:
    """Write the model into a new run's folder (a resumed run goes on with the one its folder
    has) and start the engine on it; the object's state says RUNNING from here on. Raises OSError
    if the file or the process cannot be made. The settings are the caller's to check."""
    settings = obj.creeper
    model_path = os.path.join(run_dir, MODEL_FILE)
    if not resume:
        engine_model.write_model(model, model_path)
    process = EvolveProcess(evolve_args(model_path, run_dir, settings, resume), ENGINE_PARENT)
    settings.run_dir = run_dir
    settings.status = 'RUNNING'
    settings.message = ""
    if not resume:
        # The best genome, history and graph of the creature's previous run stay until this
        # run's first generation replaces them: Bake works meanwhile, and a run that fails at
        # its start takes nothing away.
        settings.generation = 0
        settings.best = settings.mean = settings.elapsed = settings.eta = 0.0
    settings.generations_total = settings.generations
    run = _runs[obj.session_uid] = Run(obj, process, run_dir)
    _remember(obj)
    return run


def pump(run: Run, timeout: float = 0.0) -> bool:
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
        _redraw_all()
    return _runs.get(run.object_uid) is run


def _apply(run: Run, event: dict) -> None:
    """One event from the child into the object's saved state (shared by both modes)."""
    kind = event.get("event")
    if kind == "error":
        run.error = str(event.get("message", ""))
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
        run.generation = settings.generation = int(event.get("generation", run.generation))
        run.generations = settings.generations_total = int(event.get("generations",
                                                                     run.generations))
        settings.elapsed = float(event.get("elapsed", 0.0))
        run.eta = settings.eta = float(event.get("eta", 0.0))
        run.best = float(event.get("best", run.best))
        if kind == "generation" and bpy.app.background:
            # blender -b: a line per generation, as `evolve` prints in a terminal.
            print(f"Creeper {run.object_name}: generation {run.generation}/{run.generations}, "
                  f"best fitness {run.best:.3f}", flush=True)
    elif kind == "done":
        settings.status = 'DONE'
    elif kind == "stopped":
        settings.status = 'STOPPED'


def _load_results(obj, run_dir: str):
    """The results of the run folder's checkpoint into the object, once it has some: best
    genome, history, and the generation, best and mean from that history. The folder can be ahead
    of the object (a resumed run, a run killed before its last event, a file saved mid-run), and
    its checkpoint is where Resume goes on from: not history.json and best.json, which are written
    before it and so can be a generation ahead of it. Returns the checkpoint's run, None if there
    were no results to load."""
    if not run_dir or not os.path.isfile(os.path.join(run_dir, CHECKPOINT_FILE)):
        return None
    try:
        model, _ = engine_model.read_model(os.path.join(run_dir, MODEL_FILE))
        checkpoint = load_checkpoint(os.path.join(run_dir, CHECKPOINT_FILE), model)
    except (engine_model.ModelError, CheckpointError):
        return None     # Resume says what is wrong with the folder
    genome = checkpoint.best_genome()
    if genome is None:
        return None     # a new run keeps the previous gait until its first generation
    settings = obj.creeper
    settings.best_genome = json_text(genome.to_dict())
    settings.history = json_text(checkpoint.history_dict())
    fitness = checkpoint.history
    if fitness:
        settings.generation = len(fitness)
        settings.best = float(fitness[-1].max())
        settings.mean = float(fitness[-1].mean())
    graph.update_graph(obj, fitness)
    return checkpoint


def _done_message(settings) -> str:
    return f"Done: {settings.generation} generations, best fitness {settings.best:.3f}"


def _finish(run: Run, settings, event: dict) -> None:
    code = event["returncode"]
    if code == 0:
        settings.status = 'DONE'
        settings.message = _done_message(settings)
    elif code == 130 or run.process.stop_requested_at is not None and not run.error:
        settings.status = 'STOPPED'
        settings.message = f"Stopped after generation {settings.generation}"
    else:
        tail = event.get("stderr", "").strip().splitlines()
        reason = run.error or (tail[-1] if tail else "no message")
        settings.status = 'ERROR'
        settings.message = f"Evolution failed (exit code {code}): {reason}"


def _redraw_all() -> None:
    wm = bpy.context.window_manager
    for window in wm.windows if wm else ():
        for area in window.screen.areas:
            if area.type in {'VIEW_3D', 'STATUSBAR', 'IMAGE_EDITOR', 'PROPERTIES'}:
                area.tag_redraw()


class CREEPER_OT_evolve(bpy.types.Operator):
    """Evolve a walking gait for the active creature in a background process"""
    bl_idname = "creeper.evolve"
    bl_label = "Evolve Gait"

    resume: bpy.props.BoolProperty(
        name="Resume", options={'SKIP_SAVE'},
        description="Continue the creature's last run from its checkpoint instead of starting "
                    "a new one")

    @classmethod
    def poll(cls, context):
        # A previewing mesh shows a simulated frame, not the drawn creature.
        if not creature_poll(cls, context):
            return False
        if run_of(context.active_object) is not None:
            cls.poll_message_set("The creature is already evolving: Stop it first")
            return False
        return True

    @classmethod
    def description(cls, context, properties):
        if properties.resume:
            return "Continue the active creature's last run from its checkpoint"
        return cls.__doc__

    def execute(self, context):
        obj = context.active_object
        model = mesh_model.model_or_report(self, obj)
        if model is None:
            return {'CANCELLED'}
        if model.n_muscles == 0:
            self.report({'ERROR'}, f"{obj.name}: the mesh has no muscles; select edges in edit "
                                   "mode and use Edge > Mark Muscle")
            return {'CANCELLED'}
        if run_of(obj) is not None:
            self.report({'ERROR'}, f"{obj.name} is already evolving; stop it first")
            return {'CANCELLED'}
        if not self.resume:
            try:
                check_ground(model, settings_from_flags(settings_flags(obj.creeper)),
                             near="the object's origin")
            except (SettingsError, TerrainError) as e:
                self.report({'ERROR'}, f"{obj.name}: {e}")
                return {'CANCELLED'}
        run_dir = self._resume_dir(obj, model) if self.resume else self._new_dir(obj)
        if run_dir is None:
            return {'CANCELLED'}
        try:
            self._run = start_run(obj, model, run_dir, self.resume)
        except OSError as e:
            self.report({'ERROR'}, f"cannot start the evolution in {run_dir}: "
                                   f"{e.strerror or e}")
            return {'CANCELLED'}
        if bpy.app.background or context.window is None:
            return self._run_to_end()
        self._timer = context.window_manager.event_timer_add(TIMER_SECONDS, window=context.window)
        context.window_manager.modal_handler_add(self)
        self.report({'INFO'}, f"{obj.name}: evolving in the background ({run_dir})")
        return {'RUNNING_MODAL'}

    def _new_dir(self, obj):
        try:
            return new_run_dir(obj)
        except OSError as e:
            self.report({'ERROR'}, f"{e.filename}: cannot create the run folder: "
                                   f"{e.strerror or e}")
            return None

    def _resume_dir(self, obj, model):
        run_dir = obj.creeper.run_dir
        if not run_dir or not os.path.isfile(os.path.join(run_dir, CHECKPOINT_FILE)):
            self.report({'ERROR'}, f"{obj.name}: no checkpoint to resume"
                                   + (f" in {run_dir}" if run_dir else "") +
                                   "; Evolve starts a new run")
            return None
        # A copy of the creature (Shift+D) copies its run folder too, and names can change, so
        # which of them made the run is unknown: neither goes on with it until the copy has its own.
        others = [o.name for o in bpy.data.objects if o != obj and o.creeper.run_dir == run_dir]
        if others:
            self.report({'ERROR'}, f"{obj.name} shares its run with {', '.join(others)} (one is a "
                                   "copy): a run goes on for one creature only; Evolve Gait on the "
                                   "copy gives it a run of its own, and then the other resumes")
            return None
        try:
            previous, _ = engine_model.read_model(os.path.join(run_dir, MODEL_FILE))
        except engine_model.ModelError as e:
            self.report({'ERROR'}, f"cannot resume: {e}")
            return None
        if previous.fingerprint() != model.fingerprint():
            self.report({'ERROR'}, f"{obj.name}: the mesh no longer matches its run "
                                   f"({mesh_model.mesh_terms(previous.summary())}); Evolve "
                                   "starts a new run")
            return None
        # The same counts, so the same network, but a gait evolved for another shape: a moved
        # vertex, another mass or rigidity. The name may change: the run keeps its own.
        if model_hash(dataclasses.replace(previous, name=model.name)) != model_hash(model):
            self.report({'ERROR'}, f"{obj.name}: the mesh no longer matches its run (a vertex, "
                                   "mass or edge setting, or the scene's unit scale, has changed "
                                   "since); Evolve starts a new "
                                   "run")
            return None
        # The run goes on with its own settings: refuse a panel that says otherwise.
        try:
            run = check_resume(os.path.join(run_dir, CHECKPOINT_FILE), previous,
                               settings_flags(obj.creeper))
        except ResumeMismatch as e:
            prop = {flag: name for name, flag in SETTINGS_FLAGS.items()}[e.option]
            label = obj.creeper.bl_rna.properties[prop].name
            self.report({'ERROR'}, f"{obj.name}: its run was made with {label} {_shown(e.made)}, "
                                   f"not {_shown(e.given)}: set it back to resume, or Evolve Gait "
                                   "starts a new run")
            return None
        except (CheckpointError, SettingsError) as e:
            self.report({'ERROR'}, f"{obj.name}: cannot resume: {e}")
            return None
        if run.generation >= obj.creeper.generations:
            self.report({'ERROR'}, f"{obj.name}: its run has {run.generation} generations "
                                   "already; raise Generations above that to resume")
            return None
        return run_dir

    def _run_to_end(self):
        """Background mode (blender -b): wait for the run (_apply prints each generation)."""
        while pump(self._run, timeout=1.0):
            pass
        return self._report_end()

    def _report_end(self):
        obj = self._run.find_object()
        if obj is None:
            self.report({'WARNING'}, f"{self._run.object_name} was deleted during its run")
            return {'CANCELLED'}
        settings = obj.creeper
        if settings.status == 'ERROR':
            self.report({'ERROR'}, f"{self._run.object_name}: {settings.message}")
            return {'CANCELLED'}
        self.report({'INFO'}, f"{self._run.object_name}: {settings.message}")
        return {'FINISHED'}

    def modal(self, context, event):
        run = self._run
        if event.type == 'ESC' and event.value == 'PRESS':
            run.process.stop()
            return {'RUNNING_MODAL'}
        if event.type != 'TIMER':
            return {'PASS_THROUGH'}
        if pump(run):
            return {'PASS_THROUGH'}
        context.window_manager.event_timer_remove(self._timer)
        _redraw_all()
        return self._report_end()

    def cancel(self, context):
        # Blender ends modal operators itself when a file is loaded or it quits.
        context.window_manager.event_timer_remove(self._timer)
        if _runs.get(self._run.object_uid) is self._run:
            self._run.process.stop_and_wait()
            _runs.pop(self._run.object_uid, None)


class CREEPER_OT_evolve_stop(bpy.types.Operator):
    """Stop the active creature's evolution; its checkpoint stays for Resume"""
    bl_idname = "creeper.evolve_stop"
    bl_label = "Stop Evolution"

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and run_of(obj) is not None

    def execute(self, context):
        run_of(context.active_object).process.stop()
        return {'FINISHED'}


class CREEPER_OT_settings_preset(bpy.types.Operator):
    """Set the active creature's evolution settings from a preset (seed and workers are kept)"""
    bl_idname = "creeper.settings_preset"
    bl_label = "Evolution Preset"
    bl_options = {'REGISTER', 'UNDO'}

    preset: bpy.props.EnumProperty(name="Preset",
                                   items=[(k, v[0], v[1]) for k, v in PRESETS.items()])

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type != 'MESH':
            cls.poll_message_set("Select the creature's mesh")
            return False
        if run_of(obj) is not None:
            cls.poll_message_set("The creature is evolving: its settings are the run's")
            return False
        return True

    def execute(self, context):
        apply_preset(context.active_object.creeper, self.preset)
        return {'FINISHED'}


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
        checkpoint = _load_results(obj, settings.run_dir)
        # The folder may know of more generations (resumed further elsewhere) or of fewer (a
        # resume for more, cut off before its first write: not done).
        total = asked if checkpoint is None else checkpoint.settings.generations
        settings.generations_total = max(asked, total)
        if checkpoint is not None and checkpoint.finished() and asked <= total:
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


CLASSES = (CREEPER_OT_evolve, CREEPER_OT_evolve_stop, CREEPER_OT_settings_preset)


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

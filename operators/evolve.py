"""Evolve a gait in the background: `creeper.evolve` (also Resume), `creeper.evolve_stop` and
`creeper.settings_preset`.

In a window the evolve operator is modal: it polls its run (evolve_runs) on a timer and never
blocks; in background mode (`blender -b`, the bpy module) it waits on the same reader until the
run ends.
"""

from __future__ import annotations

import dataclasses
import os

import bpy

from ..creeper_addon import model as engine_model
from ..creeper_addon import runlock
from ..creeper_addon.cmd_evolve import (ResumeMismatch, behind_message, check_resume,
                                         settings_from_flags)
from ..creeper_addon.evolve import CHECKPOINT_FILE, CheckpointError, check_ground
from ..creeper_addon.settings import SettingsError
from ..creeper_addon.genome import model_hash
from ..creeper_addon.terrain import TerrainError
from ..properties.presets import PRESETS, SETTINGS_FLAGS, apply_preset, settings_flags
from . import mesh_model
from .checks import active_mesh, idle_creature_poll
from .evolve_runs import end_run, pump, redraw_all, run_of, start_run
from .run_setup import MODEL_FILE, Evaluation, new_run_dir

TIMER_SECONDS = 0.25


def _shown(value) -> str:
    if isinstance(value, bool):
        return "on" if value else "off"
    return f"{value:g}" if isinstance(value, float) else str(value)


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
        return idle_creature_poll(cls, context,
                                  "The creature is already evolving: Stop it first")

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
        try:
            evaluation = Evaluation()
        except ValueError as e:
            self.report({'ERROR'}, f"{obj.name}: cannot evolve: {e}")
            return {'CANCELLED'}
        run_dir = self._resume_dir(obj, model) if self.resume else self._new_dir(obj)
        if run_dir is None:
            return {'CANCELLED'}
        try:
            self._run = start_run(obj, model, run_dir, self.resume, evaluation)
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
        # Another Blender window, or a terminal, may be writing the folder.
        refused = runlock.refusal(run_dir)
        if refused:
            self.report({'ERROR'}, f"{obj.name}: cannot resume: {refused}")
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
            self.report({'ERROR'}, f"{obj.name}: cannot resume: "
                                   f"{behind_message(run.generation, obj.creeper.generations)}")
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
        redraw_all()
        return self._report_end()

    def cancel(self, context):
        # Blender ends modal operators itself when a file is loaded or it quits.
        context.window_manager.event_timer_remove(self._timer)
        end_run(self._run)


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
        obj = active_mesh(context)
        if obj is None:
            cls.poll_message_set("Select the creature's mesh")
            return False
        if run_of(obj) is not None:
            cls.poll_message_set("The creature is evolving: its settings are the run's")
            return False
        return True

    def execute(self, context):
        apply_preset(context.active_object.creeper, self.preset)
        return {'FINISHED'}


CLASSES = (CREEPER_OT_evolve, CREEPER_OT_evolve_stop, CREEPER_OT_settings_preset)

"""creeper.load_run: bring a run evolved elsewhere (the command line, another machine, a farm)
into the active creature, from its run folder or a genome file (best.json).

The engine reads the run (runresults: a folder as of its last complete generation) and checks it
was evolved for this mesh as Resume checks a checkpoint; only then does the creature take its
gait, history, graph and settings, as after an evolution in Blender: Bake, Preview and Evolve
(which would repeat the run) work from there. A run from elsewhere does not become the creature's
run folder: Resume is for runs Blender started, and never writes into a folder it did not make;
a file of the creature's own run folder (its best-ever.json, say) keeps that folder for Resume.
"""

from __future__ import annotations

import os

import bpy
from bpy_extras.io_utils import ImportHelper

from ..creeper_addon.runresults import RunReadError, read_run
from ..properties.presets import apply_settings
from . import mesh_model
from .checks import idle_creature_poll, report_warnings
from .evolve_runs import forget, run_of, show_results


class CREEPER_OT_load_run(bpy.types.Operator, ImportHelper):
    """Load a gait evolved outside Blender into the active creature: choose a run folder (the
    one `evolve --out` wrote), or a best.json"""
    bl_idname = "creeper.load_run"
    bl_label = "Load Run"
    bl_options = {'REGISTER', 'UNDO'}

    filename_ext = ".json"
    filter_glob: bpy.props.StringProperty(default="*.json", options={'HIDDEN'})

    @classmethod
    def poll(cls, context):
        return idle_creature_poll(cls, context, "The creature is evolving: Stop it first")

    def execute(self, context):
        obj = context.active_object
        if run_of(obj) is not None:
            self.report({'ERROR'}, f"{obj.name} is evolving; stop it first")
            return {'CANCELLED'}
        model = mesh_model.model_or_report(self, obj)
        if model is None:
            return {'CANCELLED'}
        path = os.path.normpath(bpy.path.abspath(self.filepath)) if self.filepath else ""
        if not path:
            self.report({'ERROR'}, "choose a run folder or a best.json to load")
            return {'CANCELLED'}
        try:
            results = read_run(path, model)
        except RunReadError as e:
            self.report({'ERROR'}, f"{obj.name}: cannot load the run: "
                                   f"{mesh_model.mesh_terms(str(e))}")
            return {'CANCELLED'}
        report_warnings(self, results.warnings)
        settings = obj.creeper
        unheld = apply_settings(settings, results.settings)
        show_results(obj, results)
        settings.generations_total = results.settings.generations
        settings.elapsed = settings.eta = 0.0
        if not _in_folder(results.source, settings.run_dir):
            settings.run_dir = ""       # Resume goes on with the creature's own run only
        settings.loaded_from = results.source
        settings.status = 'LOADED'
        settings.message = (f"Loaded generation {results.generations_done} of "
                            f"{results.settings.generations}, best fitness "
                            f"{results.genome.fitness or 0.0:.3f}, from {results.source}")
        forget(obj)
        if unheld:
            self.report({'WARNING'}, f"{obj.name}: warning: the panel cannot hold the run's "
                                     f"{', '.join(unheld)}, so Evolve here would not repeat it")
        self.report({'INFO'}, f"{obj.name}: {settings.message}")
        return {'FINISHED'}


def _in_folder(path: str, folder: str) -> bool:
    """Whether `path` is `folder` or a file in it."""
    if not folder:
        return False
    folder = os.path.realpath(bpy.path.abspath(folder))
    path = os.path.realpath(path)
    return path == folder or os.path.dirname(path) == folder


CLASSES = (CREEPER_OT_load_run,)

"""The Creeper tab of the 3D viewport's sidebar: the creature, its evolution settings, the live
run."""

import bpy

from ..creeper_addon.cli_common import format_clock as clock
from ..operators import evolve_runs, mesh_model
from ..operators.checks import active_mesh

CATEGORY = "Creeper"


class _Panel:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = CATEGORY


class CREEPER_PT_creature(_Panel, bpy.types.Panel):
    bl_label = "Creature"

    def draw(self, context):
        layout = self.layout
        obj = active_mesh(context)
        if obj is None:
            layout.label(text="Select a mesh creature, or add one:")
            layout.menu("CREEPER_MT_add", icon='ADD')
            return
        mesh = obj.data
        if not mesh.is_editmode:
            muscles = int(mesh_model.read_muscles(mesh).sum())
            pairs = len(set(mesh_model.read_pairs(mesh).tolist()) - {0})
            layout.label(text=f"{len(mesh.vertices)} vertices, {len(mesh.edges)} edges, "
                              f"{muscles} muscles" + (f", {pairs} pairs" if pairs else ""),
                         icon='MESH_DATA')
        layout.prop(obj.creeper, "model_name", text="Name")
        layout.operator("creeper.check_model", icon='CHECKMARK')
        if context.mode == 'EDIT_MESH':
            row = layout.row(align=True)
            row.operator("creeper.mark_muscle")
            row.operator("creeper.clear_muscle")
            row = layout.row(align=True)
            row.operator("creeper.mark_pair")
            row.operator("creeper.clear_pair")


class CREEPER_PT_evolve(_Panel, bpy.types.Panel):
    bl_label = "Evolve"

    @classmethod
    def poll(cls, context):
        return active_mesh(context) is not None

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        settings = obj.creeper
        run = evolve_runs.run_of(obj)

        row = layout.row(align=True)
        row.operator_menu_enum("creeper.settings_preset", "preset", text="Presets",
                               icon='PRESET')
        col = layout.column(align=True)
        col.enabled = run is None
        for name in ("population", "generations", "seconds"):
            col.prop(settings, name)

        row = layout.row(align=True)
        row.scale_y = 1.4
        if run is None:
            row.operator("creeper.evolve", icon='PLAY')
            if settings.run_dir and settings.status != 'NONE':
                row.operator("creeper.evolve", text="Resume", icon='FILE_REFRESH').resume = True
        else:
            row.operator("creeper.evolve_stop", text="Stop", icon='PAUSE')
        layout.operator("creeper.load_run", text="Load Run...", icon='IMPORT')

        self.draw_run(layout, settings, run)

    @staticmethod
    def draw_run(layout, settings, run):
        if settings.status == 'NONE':
            return
        box = layout.box()
        total = max(settings.generations_total, 1)
        text = f"Generation {settings.generation} / {settings.generations_total}"
        box.progress(factor=min(settings.generation / total, 1.0), type='BAR', text=text)
        status = bpy.types.UILayout.enum_item_name(settings, "status", settings.status)
        col = box.column(align=True)
        col.label(text=f"{status}" + (f", ETA {clock(settings.eta)}" if run else ""),
                  icon='ERROR' if settings.status == 'ERROR' else 'TIME')
        if run is not None:
            # Where the generations go: this machine, or the farm the preferences name.
            col.label(text=f"Evaluating on {run.evaluation}" if run.evaluation
                      else f"Starting on {run.destination}",
                      icon='NETWORK_DRIVE' if run.remote else 'DESKTOP')
            if run.compiling:
                col.label(text=run.compiling, icon='SETTINGS')
        if settings.generation and settings.history:
            col.label(text=f"Last generation: best {settings.best:.3f}, mean {settings.mean:.3f}")
        elif settings.generation:
            col.label(text=f"Best fitness {settings.best:.3f} (no history loaded)")
        if settings.best_ever_genome:
            # Shown as (read-only) properties for their tooltips: why the latest best can fall.
            values = col.column(align=True)
            values.enabled = False
            values.prop(settings, "best", text="Latest Best")
            values.prop(settings, "best_ever",
                        text=f"Best Ever (generation {settings.best_ever_generation})")
        if settings.generation and settings.history:
            col.label(text=f"Champion: {settings.champion_speed:.2f} m/s "
                           f"({settings.champion_body_speed:.2f} body lengths/s), tilt "
                           f"{settings.champion_tilt:.0f}°")
            fell = "-" if settings.fell_share < 0 else f"{100 * settings.fell_share:.0f}%"
            col.label(text=f"Fell {fell}, broke physics {100 * settings.unphysical_share:.0f}%, "
                           f"backwards {100 * settings.backwards_share:.0f}%")
        if settings.diagnosis:
            for k, line in enumerate(_wrap(settings.diagnosis, 48)):
                col.label(text=line, icon='ERROR' if k == 0 else 'BLANK1')
        if settings.ran_on:
            col.label(text=f"Simulated with {settings.ran_on}")
        if settings.message and run is None:
            for line in _wrap(settings.message, 48):
                col.label(text=line)
        image = settings.graph
        if image is not None and image.preview is not None:
            box.template_icon(icon_value=image.preview.icon_id, scale=9.0)
        if settings.loaded_from:
            box.label(text=settings.loaded_from, icon='IMPORT')
        else:
            box.label(text=settings.run_dir, icon='FILE_FOLDER')


def _wrap(text, width):
    words, lines = text.split(), [""]
    for word in words:
        if lines[-1] and len(lines[-1]) + len(word) >= width:
            lines.append("")
        lines[-1] = f"{lines[-1]} {word}".strip()
    return lines


class _SettingsPanel(_Panel):
    """A closed sub-panel of Evolve listing some settings, locked while the creature evolves."""
    bl_parent_id = "CREEPER_PT_evolve"
    bl_options = {'DEFAULT_CLOSED'}
    settings = ()

    def draw(self, context):
        col = self.layout.column(align=True)
        col.enabled = evolve_runs.run_of(context.active_object) is None
        creeper = context.active_object.creeper
        for name in self.settings:
            row = col.row(align=True)
            row.active = not (name == "friction" and creeper.friction_infinite)
            row.prop(creeper, name)


class CREEPER_PT_evolve_terrain(_SettingsPanel, bpy.types.Panel):
    bl_label = "Terrain"
    settings = ("bump_height", "bump_length", "roughness", "slope")


class CREEPER_PT_evolve_physics(_SettingsPanel, bpy.types.Panel):
    bl_label = "Physics"
    settings = ("gravity", "drag", "self_collision", "friction_infinite", "friction", "backend")


class CREEPER_PT_evolve_style(_SettingsPanel, bpy.types.Panel):
    """The style terms of the fitness: each 0 is off (the paper's eq. 14)."""
    bl_label = "Style"
    settings = ("target_speed", "speed_unit", "upright_weight", "regularity_weight",
                "smoothness_weight")


class CREEPER_PT_evolve_advanced(_SettingsPanel, bpy.types.Panel):
    bl_label = "Genetic Algorithm"
    settings = ("energy_weight", "fall_angle", "mutation", "crossover", "elites", "final_trials",
                "hidden", "pairs", "seed", "workers")


def _draw_status(self, context):
    """Status-bar text while runs go on, so the user sees them from any workspace."""
    for run in evolve_runs.active_runs():
        text = (f"Creeper {run.object_name}: generation {run.generation}/{run.generations}, "
                f"best {run.best:.2f}, ETA {clock(run.eta)}")
        self.layout.progress(factor=run.generation / max(run.generations, 1), type='RING',
                             text=text)


CLASSES = (CREEPER_PT_creature, CREEPER_PT_evolve, CREEPER_PT_evolve_style,
           CREEPER_PT_evolve_terrain, CREEPER_PT_evolve_physics, CREEPER_PT_evolve_advanced)


def register_properties():
    bpy.types.STATUSBAR_HT_header.append(_draw_status)


def unregister_properties():
    bpy.types.STATUSBAR_HT_header.remove(_draw_status)

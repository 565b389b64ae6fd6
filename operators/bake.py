"""creeper.bake: the creature's best gait as keyframed armature animation (docs/formats.md,
"In Blender").

The engine simulates; this module reads the scene (the creature, its stored gait, its ground),
runs the engine, and has bake_build turn the trajectory into Blender data, replacing the
creature's previous bake (bake_record) only once the new one is whole.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time

import bpy
import numpy as np

from ..creeper_addon.bake_cycle import cycle_figures, loop_frames
from ..creeper_addon.bake_ground import cross_section, upper_envelope
from ..creeper_addon.bake_space import in_scene_units
from ..creeper_addon.cycle import CycleError, walk_cycle
from ..creeper_addon.genome import GenomeError, genome_from_dict
from ..creeper_addon.replay import replay_for
from ..creeper_addon.simulate import PhysicsParams, simulate_trajectory
from ..creeper_addon.terrain import (Terrain, TerrainError, TerrainParams, check_under,
                                     flat_terrain, random_terrain)
from ..properties.bake import LAST_FRAME
from ..properties.presets import panel_value
from .bake_build import bind_rig, build
from .bake_loop import kept_tracks
from .bake_record import bake_ids, replace_bake
from .checks import creature_poll, report_warnings
from .mesh_model import (MeshModelError, decimal, mesh_terms, metres_per_unit,
                         model_from_object)


CYCLE_START = 1
"""the frame a walk cycle's loop starts on (its keys run CYCLE_START ... CYCLE_START + N)."""
CYCLE_GROUND_S = 10.0
"""seconds of a walk cycle's travel the bake's ground reaches along."""


class BakeError(Exception):
    """Input the bake cannot use; the message is what the user reads."""


# --- what to simulate ------------------------------------------------------------------------

def stored_genome(creature, model):
    """The creature's champion its bake settings choose (the latest, or the best ever), as
    creeper.evolve or creeper.load_run stored it."""
    text = creature.creeper.best_genome
    if not text.strip():
        raise BakeError(f"{creature.name} has no evolved gait yet: run Evolve Gait first")
    if creature.creeper_bake.gait == 'BEST_EVER':
        text = creature.creeper.best_ever_genome
        if not text.strip():
            raise BakeError(f"{creature.name} has no best ever champion (a genome loaded "
                            "without its run has none): bake the Latest Champion")
    try:
        genome = genome_from_dict(json.loads(text), model, where=f"{creature.name}'s best genome")
    except json.JSONDecodeError as e:
        raise BakeError(f"{creature.name}'s stored genome is not valid JSON ({e})") from None
    except GenomeError as e:
        raise BakeError(str(e)) from None
    return genome


def ground_profile(ground, creature, depsgraph) -> Terrain:
    """A mesh or curve object's ground in the creature's drawing plane (its local XZ plane):
    the top of where the evaluated geometry (modifiers applied, curves as their mesh) crosses
    that plane."""
    if ground.type not in {'MESH', 'CURVE'}:
        raise BakeError(f"ground object {ground.name} is not a mesh or a curve "
                        f"(it is of type {ground.type.lower()})")
    evaluated = ground.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        # In Blender's own types, which foreach_get copies at once (others go value by value).
        co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
        edges = np.empty(len(mesh.edges) * 2, dtype=np.int32)
        mesh.edges.foreach_get("vertices", edges)
        mesh.calc_loop_triangles()
        triangles = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", triangles)
    finally:
        evaluated.to_mesh_clear()
    to_creature = np.array(creature.matrix_world.inverted() @ ground.matrix_world)
    co = co.reshape(-1, 3).astype(np.float64)
    local = (co @ to_creature[:3, :3].T + to_creature[:3, 3]) * metres_per_unit()
    a, b = cross_section(local, edges.reshape(-1, 2), triangles.reshape(-1, 3))
    if not len(a):
        raise BakeError(f"ground object {ground.name} does not cross {creature.name}'s drawing "
                        "plane (its local XZ plane), so there is no ground under it: move it "
                        "to cross that plane under the creature")
    points = upper_envelope(a, b)
    if len(points) < 2 or np.ptp(points[:, 0]) <= 1e-6:
        raise BakeError(f"ground object {ground.name} has no extent along {creature.name}'s "
                        "X axis, so it has no profile to walk on")
    return Terrain(points, source=f"ground object {ground.name}")


def bake_terrain(settings, terrain_params, creature, model, depsgraph) -> Terrain:
    """The ground chosen in the creature's bake settings, in its drawing plane."""
    if settings.ground == 'FLAT':
        return flat_terrain(model)
    if settings.ground == 'SEED':
        try:
            return random_terrain(terrain_params, settings.terrain_seed)
        except TerrainError as e:
            raise BakeError(f"{creature.name}'s terrain settings: {e}") from None
    if settings.ground_object is None:
        raise BakeError("ground is set to an object, but no ground object is chosen")
    if settings.ground_object == creature:
        raise BakeError(f"{creature.name} cannot be its own ground")
    try:
        return ground_profile(settings.ground_object, creature, depsgraph)
    except TerrainError as e:
        raise BakeError(str(e)) from None


def _panel_differs(panel, params) -> bool:
    """Whether `params` differ from a panel's fields of the same names, its float32 values read
    as the decimals shown, as the evolution is given them."""
    shown = {f.name: panel_value(panel, f.name) for f in dataclasses.fields(params)
             if f.name in panel.bl_rna.properties}
    return any(getattr(params, name) != (decimal(v) if isinstance(v, float) else v)
               for name, v in shown.items())


def settings_warnings(creature, terrain: TerrainParams | None, physics: PhysicsParams,
                      source: str) -> list[str]:
    """Warnings for the replay's terrain (None: not a random terrain) and physics settings that
    are not those the Terrain and Physics panels show."""
    out = []
    if terrain is not None and _panel_differs(creature.creeper, terrain):
        out.append(f"{creature.name}: warning: the random terrain is drawn from {source} (bump "
                   f"height {terrain.bump_height:g} m, bump length {terrain.bump_length:g} m, "
                   f"roughness {terrain.roughness:g}, slope {terrain.slope:g}°), not from the "
                   "Terrain panel's")
    if _panel_differs(creature.creeper, physics):
        friction = "" if math.isinf(physics.friction) else f", friction {physics.friction:g}"
        out.append(f"{creature.name}: warning: the physics follows {source} (gravity "
                   f"{physics.gravity:g} m/s², drag {physics.drag:g} 1/s, self-collision "
                   f"{'on' if physics.self_collision else 'off'}{friction}), not the Physics "
                   "panel's")
    return out


def bake_span(settings, scene) -> tuple[int, int, float]:
    """(first frame, frame count, frames per second): the scene's frame rate, and its frame range
    or the chosen seconds from the chosen start frame."""
    fps = scene.render.fps / scene.render.fps_base
    if settings.length == 'SCENE':
        start, count = scene.frame_start, scene.frame_end - scene.frame_start + 1
    else:
        start, count = settings.start_frame, int(math.floor(settings.seconds * fps + 1e-9)) + 1
    if count < 2:
        raise BakeError("the bake needs at least two frames: lengthen it")
    if start + count - 1 > LAST_FRAME:
        raise BakeError(f"the bake would end at frame {start + count - 1}, past Blender's last "
                        f"frame {LAST_FRAME}: start it earlier or shorten it")
    return start, count, fps


def _check_settings(creature, physics, control) -> None:
    try:
        physics.check()
        control.check()
    except ValueError as e:
        raise BakeError(f"{creature.name}'s stored settings: {e}") from None


def creature_model(creature):
    """The engine's model of `creature` and its warnings, or BakeError."""
    try:
        return model_from_object(creature)
    except MeshModelError as e:
        raise BakeError(str(e)) from None


def replay(creature, settings, depsgraph, random_seed=None) -> dict:
    """What the engine needs to run the creature on its chosen ground: its model, a controller
    (the stored best genome, or with `random_seed` a random network as `simulate --seed` makes),
    the terrain and the physics and control settings. Reads the scene, changes nothing."""
    model, warnings = creature_model(creature)
    genome = stored_genome(creature, model) if random_seed is None else None
    engine = replay_for(model, genome, random_seed or 0)
    controller, warnings = engine.controller, engine.warnings + warnings
    physics, control, terrain_params = engine.physics, engine.control, engine.terrain_params
    _check_settings(creature, physics, control)
    terrain = bake_terrain(settings, terrain_params, creature, model, depsgraph)
    warnings = warnings + settings_warnings(
        creature, terrain_params if settings.ground == 'SEED' else None, physics,
        "the engine's defaults, as `simulate --seed` uses" if random_seed is not None
        else "the settings its gait was evolved with")
    try:
        check_under(terrain, model)
    except TerrainError as e:
        raise BakeError(f"{creature.name}: {mesh_terms(str(e))}") from None
    return {"model": model, "warnings": warnings, "controller": controller,
            "terrain": terrain, "physics": physics, "control": control}


def simulate(creature, settings, scene, depsgraph) -> dict:
    """The bake's trajectory, frames (F, P, 2) in the creature's drawing plane."""
    baked = replay(creature, settings, depsgraph)
    start, count, fps = bake_span(settings, scene)
    # One step more than the frames need, so rounding to whole steps never loses the last frame.
    seconds = (count - 1) / fps + baked["physics"].dt
    trajectory = simulate_trajectory(baked["model"], baked["controller"], baked["terrain"],
                                     seconds, fps, baked["physics"], baked["control"])
    frames = np.asarray(trajectory["frames"], dtype=np.float64)[:count]
    model, frames, terrain = in_scene_units(baked["model"], frames, trajectory["terrain"],
                                            metres_per_unit())
    baked.update(start=start, fps=fps, distance=trajectory["distance"], model=model,
                 frames=frames, terrain_points=terrain)
    return baked


def simulate_cycle(creature, settings, scene) -> dict:
    """The walk cycle of the creature's best genome on flat ground at the scene's frame rate
    (cycle.walk_cycle), as a bake: frames (F, P, 2) as seen, its loop (bake_cycle.LoopFrames),
    all in Blender units; BakeError with the engine's message for a gait with no cycle."""
    model, warnings = creature_model(creature)
    genome = stored_genome(creature, model)
    _check_settings(creature, genome.physics, genome.control)
    fps = scene.render.fps / scene.render.fps_base
    try:
        cycle = walk_cycle(model, genome, strides=settings.strides, fps=fps)
    except CycleError as e:
        raise BakeError(str(e)) from None
    unit = metres_per_unit()
    loop = loop_frames(cycle, unit, settings.in_place)
    model, frames, terrain = in_scene_units(
        model, cycle.frames if settings.in_place else cycle.with_root(),
        flat_terrain(model).points, unit)
    warnings = genome.warnings + warnings + settings_warnings(
        creature, None, genome.physics, "the settings its gait was evolved with")
    return {"model": model, "warnings": warnings, "start": CYCLE_START, "fps": fps,
            "frames": frames, "loop": loop, "cycle": cycle, "ground_s": CYCLE_GROUND_S,
            "terrain_points": terrain, "distance": cycle.strides * cycle.stride_m}


def bake(context, creature, settings) -> dict:
    """Simulate and build the bake of `creature`, then replace its previous bake with it;
    raises BakeError before changing anything, and a bake that fails on the way leaves the
    previous one as it was."""
    previous = bake_ids(creature)
    if settings.ground == 'OBJECT' and settings.ground_object in previous:
        raise BakeError(f"ground object {settings.ground_object.name} is part of "
                        f"{creature.name}'s last bake, which baking again removes: duplicate it "
                        "(Shift+D) to keep it as a ground of your own")
    kept = kept_tracks(previous)
    began = time.perf_counter()
    if settings.mode == 'CYCLE':
        baked = simulate_cycle(creature, settings, context.scene)
    else:
        baked = simulate(creature, settings, context.scene, context.evaluated_depsgraph_get())
    simulated = time.perf_counter()
    baked["kept_tracks"] = kept
    if context.mode != 'OBJECT':
        bpy.ops.object.mode_set(mode='OBJECT')
    view_layer, scene = context.view_layer, context.scene
    # By name: a selected object may be part of the bake about to be replaced. The view layer's
    # own selection, as edit mode on the new rig would take in every selected armature.
    selected, active = [obj.name for obj in view_layer.objects.selected], view_layer.objects.active
    for obj in list(view_layer.objects.selected):
        obj.select_set(False)
    try:
        rig, camera = replace_bake(creature, scene, previous,
                                   lambda: build(context, creature, settings, baked))
    except BaseException:
        _reselect(view_layer, selected, active)
        raise
    bind_rig(creature, baked["model"], rig)
    if camera is not None:
        settings.replaced_camera = scene.camera.name if scene.camera is not None else ""
        scene.camera = camera
    start, count = baked["start"], len(baked["frames"])
    # A loop's last frame is its first again: the scene plays the frames before it, seamlessly.
    scene.frame_start, scene.frame_end = start, start + count - (2 if "loop" in baked else 1)
    figures = cycle_figures(baked["cycle"]) if "cycle" in baked else {"cycle_frames": 0}
    for name, value in figures.items():
        setattr(settings, name, value)
    scene.frame_set(start)
    _reselect(view_layer, selected + [creature.name], creature)
    baked["seconds"] = {"simulate": simulated - began, "build": time.perf_counter() - simulated}
    return baked


def _reselect(view_layer, names, active):
    """Select the objects named (those still there) and make `active` the active one."""
    for name in names:
        if name in view_layer.objects:
            view_layer.objects[name].select_set(True)
    view_layer.objects.active = active


class CREEPER_OT_bake(bpy.types.Operator):
    """Simulate the creature's best gait and bake it as keyframed armature animation"""

    bl_idname = "creeper.bake"
    bl_label = "Bake Gait"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context):
        return creature_poll(cls, context)

    def execute(self, context):
        creature = context.active_object
        try:
            baked = bake(context, creature, creature.creeper_bake)
        except BakeError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        report_warnings(self, baked["warnings"])
        count = len(baked["frames"])
        if "cycle" in baked:
            cycle = baked["cycle"]
            self.report({'INFO'}, (
                f"Baked {creature.name} Walk: frames {baked['start']}-{baked['start'] + count - 1}"
                f", period {cycle.period_s:.3f} s, stride {cycle.stride_m:.3f} m, speed "
                f"{cycle.speed_m_s:.3f} m/s, closure error {cycle.closure_error_pct:.2f}% of body "
                f"length (simulated in {baked['seconds']['simulate']:.1f} s)"))
            warning = cycle.warning()
            if warning:
                self.report({'WARNING'}, warning)
            return {'FINISHED'}
        self.report({'INFO'}, (
            f"Baked {creature.name}: frames {baked['start']}-{baked['start'] + count - 1}, "
            f"{baked['distance']:.2f} m forward (simulated in "
            f"{baked['seconds']['simulate']:.1f} s, built in {baked['seconds']['build']:.2f} s)"))
        return {'FINISHED'}


CLASSES = (CREEPER_OT_bake,)

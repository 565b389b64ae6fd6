"""creeper.preview: the paper's simulation mode in the viewport (docs/formats.md, "In Blender").

The creature's current network (its best genome, or a random one from a seed) walks on the ground
chosen in its bake settings, moving the mesh's vertices directly: no learning, no keyframes. Esc
ends it and puts every vertex back exactly where it was.

The engine simulates the preview's seconds up front (far faster than real time) and the timer shows
the frame due at each moment, looping. In background mode there are no timers, so the operator
plays every frame synchronously, then restores the mesh: scripts and tests see each frame through
depsgraph handlers.
"""

import time

import bpy
import numpy as np
from bpy.props import EnumProperty, FloatProperty, IntProperty

from bpy.app.handlers import persistent

from ..creeper_addon.bake_space import creature_size, in_scene_units
from ..creeper_addon.simulate import simulate_trajectory
from .bake import BakeError, replay
from .bake_build import build_ground
from .bake_record import forget_since
from .checks import creature_poll, previews, report_warnings
from .mesh_model import metres_per_unit


class _Session:
    """The mesh being driven and everything needed to put it back."""

    def __init__(self, creature, frames, ground_points, size):
        self.creature = creature
        self.uid = creature.session_uid
        self.mesh = creature.data
        self.frames = frames
        self.shown = 0
        self.rest = np.empty(len(self.mesh.vertices) * 3, dtype=np.float32)
        self.mesh.vertices.foreach_get("co", self.rest)
        self.co = self.rest.reshape(-1, 3).copy()
        # A baked rig would deform the moved vertices a second time: mute it while previewing.
        self.muted = [m for obj in bpy.data.objects if obj.data == self.mesh
                      for m in obj.modifiers if m.type == 'ARMATURE' and m.show_viewport]
        self.mute(True)
        self.ground = self.ground_args = None
        self.saved_ground_in = None
        """The collections the ground was in while a file was being saved (see add_ground)."""
        if ground_points is not None:
            x = frames[..., 0]
            self.ground_args = (ground_points, (x.min() - 3 * size, x.max() + 3 * size), size)
            self.add_ground()

    def show(self, k):
        """Put the mesh at frame k; ReferenceError once the creature is gone."""
        self.shown = k
        self.co[:, 0], self.co[:, 2] = self.frames[k, :, 0], self.frames[k, :, 1]
        mesh = self.creature.data
        mesh.vertices.foreach_set("co", self.co.ravel())
        mesh.update()

    def mute(self, muted):
        for modifier in self.muted:
            modifier.show_viewport = not muted

    def put_back(self):
        self.mesh.vertices.foreach_set("co", self.rest)
        self.mesh.update()

    def restore(self):
        previews.pop(self.uid, None)
        self.put_back()
        self.mute(False)
        self.remove_ground()

    def abandon(self):
        """The creature (or its whole file) is gone: drop what is left of the preview."""
        previews.pop(self.uid, None)
        self.remove_ground()

    def add_ground(self, collections=None):
        """The preview's ground, in `collections` if given (where it was before a save, maybe
        none), else where a bake would put it."""
        if self.ground_args is None:
            return
        created = self.creature.creeper_bake.created
        kept = len(created)
        ground = build_ground(self.creature, *self.ground_args)
        # build_ground lists what it makes as the creature's bake, which a re-bake deletes by
        # name: the preview's own ground is no part of it.
        forget_since(created, kept)
        if collections is not None:
            for collection in ground.users_collection:
                collection.objects.unlink(ground)
            for collection in collections:
                collection.objects.link(ground)
        self.ground = [ground, ground.data, *ground.data.materials]

    def remove_ground(self) -> tuple:
        """Also when the person deleted some of it during the preview; the collections its
        object was in. A ground object the person deleted stays deleted (add_ground does
        nothing more)."""
        collections = None
        if self.ground is not None:
            if _alive(self.ground[0]):
                collections = tuple(self.ground[0].users_collection)
            else:
                self.ground_args = None
            bpy.data.batch_remove([block for block in self.ground if _alive(block)])
            self.ground = None
        return collections


def _alive(block):
    try:
        block.name
    except ReferenceError:
        return False
    return True


@persistent
def _drawn_mesh_for_saving(*_args):
    """A file saved during a preview is the scene without it: the drawn creature, not the
    frame on show, and no preview ground (removed, not unlinked: an unlinked object still
    saves its mesh and material)."""
    for session in previews.values():
        session.put_back()
        session.mute(False)
        session.saved_ground_in = session.remove_ground()


@persistent
def _previews_on_after_saving(*_args):
    for session in previews.values():
        session.add_ground(session.saved_ground_in)
        session.mute(True)
        session.show(session.shown)


class CREEPER_OT_preview(bpy.types.Operator):
    """Run the creature's network live in the viewport (no keyframes); Esc stops and restores
    the mesh"""

    bl_idname = "creeper.preview"
    bl_label = "Preview Gait"
    bl_options = {'REGISTER'}

    network: EnumProperty(
        name="Network",
        items=(('BEST', "Best Genome", "The best gait evolved so far"),
               ('RANDOM', "Random", "A network with random weights from the seed")),
        default='BEST')
    seed: IntProperty(name="Seed", default=0, min=0,
                      description="Seed of the random network (as `simulate --seed`)")
    seconds: FloatProperty(name="Seconds", default=20.0, min=0.1, soft_max=120.0,
                           unit='TIME_ABSOLUTE',
                           description="Simulated time shown before the preview loops")
    frames: IntProperty(name="Frames", default=0, min=0,
                        description="Play this many frames at once and restore the mesh "
                        "(0: live until Esc; background mode plays them all)")

    @classmethod
    def poll(cls, context):
        return creature_poll(cls, context, "Select the creature's mesh, in Object Mode",
                             "The creature is already previewing", object_mode=True)

    def _start(self, context):
        creature = context.active_object
        if creature.data.shape_keys is not None:
            # The shape keys, not the vertices Preview moves, give the mesh its shape.
            raise BakeError(f"{creature.name} has shape keys, so Preview cannot move its vertices: "
                            "Bake its gait instead, or remove the shape keys")
        settings = creature.creeper_bake
        inputs = replay(creature, settings, context.evaluated_depsgraph_get(),
                        random_seed=self.seed if self.network == 'RANDOM' else None)
        self.fps = context.scene.render.fps / context.scene.render.fps_base
        trajectory = simulate_trajectory(inputs["model"], inputs["controller"],
                                         inputs["terrain"], self.seconds, self.fps,
                                         inputs["physics"], inputs["control"])
        model, frames, terrain = in_scene_units(inputs["model"], trajectory["frames"],
                                                trajectory["terrain"], metres_per_unit())
        report_warnings(self, inputs["warnings"])
        self.distance = trajectory["distance"]
        ground = terrain if settings.ground != 'OBJECT' else None
        session = previews[creature.session_uid] = _Session(creature, frames, ground,
                                                            creature_size(model,
                                                                          metres_per_unit()))
        return session

    def execute(self, context):
        try:
            session = self._start(context)
        except BakeError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        count = min(self.frames, len(session.frames)) if self.frames else len(session.frames)
        try:
            for k in range(count):
                session.show(k)
                context.view_layer.update()
        finally:
            session.restore()
        self.report({'INFO'}, f"Previewed {count} frames: {self.distance:+.2f} m in "
                              f"{self.seconds:g} s")
        return {'FINISHED'}

    def invoke(self, context, event):
        if bpy.app.background or self.frames:
            return self.execute(context)
        try:
            self.session = self._start(context)
        except BakeError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        manager = context.window_manager
        self.timer = manager.event_timer_add(1.0 / self.fps, window=context.window)
        manager.modal_handler_add(self)
        self.began = time.monotonic()
        self.area = context.area
        if self.area:
            self.area.header_text_set("Creeper preview: Esc to stop")
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type in {'ESC', 'RIGHTMOUSE'}:
            self._finish(context)
            return {'CANCELLED'}
        if event.type == 'TAB' and event.value == 'PRESS':
            # Edit mode would copy the frame on show into the edit mesh: put the drawn mesh back
            # first and let Tab through.
            self._finish(context)
            return {'CANCELLED', 'PASS_THROUGH'}
        if event.type == 'TIMER':
            try:
                due = int((time.monotonic() - self.began) * self.fps)
                self.session.show(due % len(self.session.frames))
            except ReferenceError:  # the creature was deleted or another file was loaded
                self._finish(context, restore=False)
                return {'CANCELLED'}
            if self.area:
                self.area.tag_redraw()
        return {'PASS_THROUGH'}

    def cancel(self, context):
        """Blender ends the modal itself when another file is loaded: that file's data is gone."""
        self._finish(context, restore=False)

    def _finish(self, context, restore=True):
        context.window_manager.event_timer_remove(self.timer)
        if restore:
            self.session.restore()
        else:
            self.session.abandon()
        try:
            if self.area:
                self.area.header_text_set(None)
        except ReferenceError:  # the screen went with the file
            pass


CLASSES = (CREEPER_OT_preview,)


def register_properties():
    bpy.app.handlers.save_pre.append(_drawn_mesh_for_saving)
    bpy.app.handlers.save_post.append(_previews_on_after_saving)
    bpy.app.handlers.save_post_fail.append(_previews_on_after_saving)


def unregister_properties():
    # Disabling the add-on frees a running preview without cancelling it: put its creature back.
    for session in list(previews.values()):
        try:
            session.restore()
        except ReferenceError:
            session.abandon()
    bpy.app.handlers.save_post_fail.remove(_previews_on_after_saving)
    bpy.app.handlers.save_post.remove(_previews_on_after_saving)
    bpy.app.handlers.save_pre.remove(_drawn_mesh_for_saving)

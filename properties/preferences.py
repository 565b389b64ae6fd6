"""The add-on's preferences (Edit > Preferences > Add-ons > Creeper): where runs are kept, and
what evaluates them. Preferences belong to the user, never to a .blend: a file someone sends can
neither choose an interpreter to run nor a scheduler to send work to."""

import bpy
from bpy.props import StringProperty

ADDON_PACKAGE = __package__.rpartition(".")[0]
"""The add-on's package: its preferences' bl_idname."""


class CREEPER_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_PACKAGE

    runs_folder: StringProperty(
        name="Runs Folder", subtype='DIR_PATH',
        description="Folder for new runs' files (checkpoints, history, best genome); empty: the "
                    "extension's user folder, which Blender deletes with the extension when it "
                    "is uninstalled")
    evolution_python: StringProperty(
        name="Evolution Python", subtype='FILE_PATH',
        description="Python interpreter that runs evolutions (a studio environment with Dask "
                    "or numba, say; it needs numpy); empty: Blender's own")
    dask_scheduler: StringProperty(
        name="Dask Scheduler",
        description="Evaluate evolutions on this Dask cluster: its scheduler's tcp://HOST:PORT "
                    "or tls://HOST:PORT, or local:N for N worker processes here (needs Dask "
                    "distributed in the Evolution Python); empty: this machine's processes. "
                    "Nothing connects anywhere unless this is set")
    dask_tls_ca: StringProperty(
        name="TLS Authority", subtype='FILE_PATH',
        description="Certificate authority of a tls:// scheduler (PEM)")
    dask_tls_cert: StringProperty(
        name="TLS Certificate", subtype='FILE_PATH',
        description="This machine's certificate for a tls:// scheduler (PEM)")
    dask_tls_key: StringProperty(
        name="TLS Key", subtype='FILE_PATH',
        description="The certificate's private key, unless in the certificate's file (PEM)")

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "runs_folder")
        layout.prop(self, "evolution_python")
        layout.prop(self, "dask_scheduler")
        if self.dask_scheduler.startswith("tls://"):
            for name in ("dask_tls_ca", "dask_tls_cert", "dask_tls_key"):
                layout.prop(self, name)


CLASSES = (CREEPER_AP_preferences,)

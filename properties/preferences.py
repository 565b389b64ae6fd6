"""The add-on's preferences (Edit > Preferences > Add-ons > Creeper): where runs are kept."""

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

    def draw(self, context):
        self.layout.prop(self, "runs_folder")


CLASSES = (CREEPER_AP_preferences,)

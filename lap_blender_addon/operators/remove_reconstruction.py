"""``lap.remove_reconstruction``: delete a reconstruction and every datablock it made."""

from __future__ import annotations

import bpy
from bpy.props import StringProperty

from .. import scene
from ._common import require_collection, target_collection


class LAP_OT_remove_reconstruction(bpy.types.Operator):
    """Delete the reconstruction's collection, its face, sun, camera and world, and the material and
    images only it used (nothing is left behind as an orphan)"""

    bl_idname = "lap.remove_reconstruction"
    bl_label = "Remove"
    bl_options = {"REGISTER", "UNDO"}

    collection: StringProperty(
        name="Collection",
        description="LAP collection to remove (empty: the active object's, else the last one built)",
        options={"SKIP_SAVE"},
    )

    @classmethod
    def poll(cls, context):
        return context.scene is not None and target_collection(context) is not None

    def execute(self, context):
        coll = require_collection(self, context, "remove")
        if coll is None:
            return {"CANCELLED"}
        name = coll.name
        scene.remove_reconstruction(coll)
        self.report({"INFO"}, f"Removed '{name}'")
        return {"FINISHED"}


classes = (LAP_OT_remove_reconstruction,)

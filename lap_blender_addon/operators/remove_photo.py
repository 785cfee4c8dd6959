"""``lap.remove_photo``: remove one photo (the active one by default) from the list."""

from __future__ import annotations

import bpy
from bpy.props import IntProperty


class LAP_OT_remove_photo(bpy.types.Operator):
    """Remove the selected photo from the LAP Face photo list (the file stays on disk)"""

    bl_idname = "lap.remove_photo"
    bl_label = "Remove Photo"
    bl_options = {"REGISTER", "UNDO"}

    index: IntProperty(name="Index", description="Photo to remove (-1: the active one)", default=-1, min=-1)

    @classmethod
    def poll(cls, context):
        return context.scene is not None and len(context.scene.lap.photos) > 0

    def execute(self, context):
        s = context.scene.lap
        i = s.active_photo_index if self.index < 0 else self.index
        if not 0 <= i < len(s.photos):
            self.report({"ERROR"}, f"There is no photo number {i + 1}; select a photo in the list")
            return {"CANCELLED"}
        name = s.photos[i].name
        s.photos.remove(i)
        if s.target_index > i or s.target_index >= len(s.photos):
            s.target_index = max(0, s.target_index - 1)
        s.active_photo_index = min(i, max(0, len(s.photos) - 1))
        self.report({"INFO"}, f"Removed {name}")
        return {"FINISHED"}


classes = (LAP_OT_remove_photo,)

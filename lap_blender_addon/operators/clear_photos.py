"""``lap.clear_photos``: empty the photo list."""

from __future__ import annotations

import bpy


class LAP_OT_clear_photos(bpy.types.Operator):
    """Remove every photo from the LAP Face photo list (the files stay on disk)"""

    bl_idname = "lap.clear_photos"
    bl_label = "Clear Photos"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return context.scene is not None and len(context.scene.lap.photos) > 0

    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        s = context.scene.lap
        n = len(s.photos)
        s.photos.clear()
        s.active_photo_index = 0
        s.target_index = 0
        self.report({"INFO"}, f"Removed {n} photo(s) from the list")
        return {"FINISHED"}


classes = (LAP_OT_clear_photos,)

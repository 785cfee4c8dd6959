"""``lap.add_photos``: pick photos of one person in a file browser (several at once)."""

from __future__ import annotations

import os

import bpy
from bpy.props import BoolProperty, CollectionProperty, StringProperty

from ..paths import photo_extensions, photo_problem


class LAP_OT_add_photos(bpy.types.Operator):
    """Add photos of the same person to the LAP Face photo list"""

    bl_idname = "lap.add_photos"
    bl_label = "Add Photos"
    bl_options = {"REGISTER", "UNDO"}

    files: CollectionProperty(type=bpy.types.OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"})
    directory: StringProperty(subtype="DIR_PATH", options={"HIDDEN", "SKIP_SAVE"})
    filepath: StringProperty(subtype="FILE_PATH", options={"HIDDEN", "SKIP_SAVE"})
    # The browser shows what lap_model reads (Blender's own image filter knows no HEIC)
    filter_glob: StringProperty(default="", options={"HIDDEN", "SKIP_SAVE"})
    filter_folder: BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})

    def invoke(self, context, event):
        self.filter_glob = ";".join(f"*{ext}" for ext in photo_extensions())
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def _chosen_paths(self) -> list[str]:
        names = [f.name for f in self.files if f.name]
        if names:
            return [os.path.join(self.directory, n) for n in names]
        if self.filepath:
            return [self.filepath]
        return []

    def execute(self, context):
        settings = context.scene.lap
        chosen = self._chosen_paths()
        if not chosen:
            self.report({"ERROR"}, "No photo chosen: select one or more image files")
            return {"CANCELLED"}
        known = {os.path.normcase(os.path.abspath(bpy.path.abspath(p.filepath))) for p in settings.photos}
        added, skipped = 0, []
        for path in chosen:
            path = os.path.abspath(bpy.path.abspath(path))
            name = os.path.basename(path)
            problem = photo_problem(path)
            if problem:
                skipped.append(f"{name} ({problem})")
            elif os.path.normcase(path) in known:
                skipped.append(f"{name} (already in the list)")
            else:
                photo = settings.photos.add()
                photo.name = name
                photo.filepath = path
                known.add(os.path.normcase(path))
                added += 1
        if added:
            settings.active_photo_index = len(settings.photos) - 1
        if skipped:
            self.report({"WARNING"}, f"Added {added} photo(s); skipped {', '.join(skipped)}")
        else:
            self.report({"INFO"}, f"Added {added} photo(s)")
        return {"FINISHED"} if added else {"CANCELLED"}


classes = (LAP_OT_add_photos,)

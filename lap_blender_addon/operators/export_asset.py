"""``lap.export_asset``: write a reconstruction as .blend / .glb / .obj / .fbx into a folder."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty

from .. import export
from ._common import require_collection, target_collection


class LAP_OT_export_asset(bpy.types.Operator):
    """Export the selected LAP Face reconstruction as face assets (.blend, .glb, .obj, .fbx)"""

    bl_idname = "lap.export_asset"
    bl_label = "Export Face Asset"

    directory: StringProperty(name="Folder", subtype="DIR_PATH")
    formats: EnumProperty(
        name="Formats",
        items=(
            ("BLEND", ".blend", "Blender file with the images packed"),
            ("GLB", ".glb", "glTF binary (mesh, material, embedded texture)"),
            ("OBJ", ".obj", "Wavefront OBJ + MTL + PNG texture"),
            ("FBX", ".fbx", "FBX with the texture embedded"),
        ),
        options={"ENUM_FLAG"},
        default={"BLEND", "GLB", "OBJ", "FBX"},
    )
    overwrite: BoolProperty(name="Overwrite", description="Replace files that already exist", default=False)
    collection: StringProperty(
        name="Collection",
        description="LAP collection (empty: the active object's, else the last one built)",
        options={"SKIP_SAVE"},
    )
    filter_folder: BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})

    @classmethod
    def poll(cls, context):
        return context.scene is not None and target_collection(context) is not None

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        coll = require_collection(self, context, "export")
        if coll is None:
            return {"CANCELLED"}
        if not self.directory:
            self.report({"ERROR"}, "Choose a folder to export into")
            return {"CANCELLED"}
        if not self.formats:
            self.report({"ERROR"}, "Tick at least one format")
            return {"CANCELLED"}
        formats = [f for f in export.FORMATS if f in self.formats]
        try:
            written = export.export_collection(coll, self.directory, formats, overwrite=self.overwrite)
        except export.ExportError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except (RuntimeError, OSError) as e:
            self.report({"ERROR"}, f"Export failed ({e}); check that the folder is writable")
            return {"CANCELLED"}
        n = sum(len(v) for k, v in written.items() if k != "timings")
        self.report({"INFO"}, f"Exported '{coll.name}' ({', '.join(formats)}): {n} files in {self.directory}")
        return {"FINISHED"}


classes = (LAP_OT_export_asset,)

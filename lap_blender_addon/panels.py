"""The LAP tab of the 3D Viewport sidebar (N panel): photos, settings, progress, results."""

from __future__ import annotations

import bpy

from . import jobs, keys
from .operators._common import target_collection
from .properties import split_warnings


class LAP_UL_photos(bpy.types.UIList):
    """The photo list: name, target toggle, and the aggregation weight once reconstructed."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.prop(item, "is_target", text="", icon="SOLO_ON" if item.is_target else "SOLO_OFF", emboss=False)
        row.label(text=item.name or bpy.path.basename(item.filepath), icon="IMAGE_DATA")
        if item.has_result:
            sub = row.row()
            sub.alignment = "RIGHT"
            sub.label(text=f"{item.weight:.2f}", icon="ERROR" if item.warnings else "NONE")


class _SidebarPanel:
    """Where every LAP Face panel lives: the LAP tab of the 3D Viewport's sidebar."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "LAP"


class LAP_PT_reconstruct(_SidebarPanel, bpy.types.Panel):
    bl_idname = "LAP_PT_reconstruct"
    bl_label = "Reconstruct from photos"

    def draw(self, context):
        layout = self.layout
        s = context.scene.lap

        layout.label(text="Photos of one person (star: the target)")
        row = layout.row()
        row.template_list("LAP_UL_photos", "", s, "photos", s, "active_photo_index", rows=3)
        col = row.column(align=True)
        col.operator("lap.add_photos", icon="ADD", text="")
        col.operator("lap.remove_photo", icon="REMOVE", text="")
        col.separator()
        col.operator("lap.clear_photos", icon="X", text="")

        if 0 <= s.active_photo_index < len(s.photos):
            _draw_photo_result(layout, s.photos[s.active_photo_index])

        col = layout.column()
        col.use_property_split = True
        col.use_property_decorate = False
        _draw_asset(col, s)
        for name in _SETTINGS_BEFORE_DENOISE:
            col.prop(s, name)
        sub = col.column()
        sub.enabled = s.texture_source == "PHOTOS"  # the network's albedo carries no photo's grain
        sub.prop(s, "texture_denoise")
        for name in _SETTINGS_AFTER_DENOISE:
            col.prop(s, name)

        _draw_job(layout, s)


# The reconstruction settings in the panel's order, around the denoise toggle (which greys out when the
# texture is not made from the photos).
_SETTINGS_BEFORE_DENOISE = ("resolution", "mesh_density", "depth_scale", "collection_fit", "refine_steps",
                            "texture_source", "texture_size")  # fmt: skip
_SETTINGS_AFTER_DENOISE = ("device", "detect", "normal_map", "set_camera", "set_world")


def _draw_photo_result(layout, photo) -> None:
    """The active photo's aggregation weight, crop and warnings, once it has been reconstructed."""
    if not photo.has_result:
        return
    box = layout.box()
    box.label(text=f"Aggregation weight: {photo.weight:.3f}")
    x0, y0, x1, y1 = photo.crop_box
    box.label(text=f"Crop: ({x0}, {y0}) to ({x1}, {y1})" + ("" if photo.detected else " (not detected)"))
    for text in split_warnings(photo.warnings):
        box.label(text=text, icon="ERROR")


def _draw_job(layout, s) -> None:
    """The running job's progress and cancel button, or the Reconstruct button and the last job's message."""
    job = jobs.current()
    if job is not None:
        layout.progress(factor=job.fraction, type="BAR", text=job.status)
        layout.operator("lap.cancel", icon="CANCEL")
        return
    row = layout.row()
    row.scale_y = 1.5
    row.enabled = len(s.photos) > 0
    row.operator("lap.reconstruct", icon="USER")
    last = jobs.last()
    if last is not None and last.message:
        icon = {jobs.DONE: "CHECKMARK", jobs.CANCELLED: "CANCEL"}.get(last.state, "ERROR")
        layout.label(text=last.message, icon=icon)


def _draw_asset(col, s) -> None:
    """Asset (face relief / full head / both) and the head's expression and detail settings."""
    col.prop(s, "asset")
    sub = col.column()
    sub.enabled = s.asset != "FACE"  # the face relief has no shape keys
    sub.prop(s, "head_expression")
    sub.prop(s, "head_detail")


class LAP_PT_result(_SidebarPanel, bpy.types.Panel):
    bl_idname = "LAP_PT_result"
    bl_label = "Result"
    bl_parent_id = "LAP_PT_reconstruct"

    def draw(self, context):
        layout = self.layout
        coll = target_collection(context)
        if coll is None:
            layout.label(text="No reconstruction yet", icon="INFO")
            return
        layout.label(text=coll.name, icon="OUTLINER_COLLECTION")
        layout.label(text=f"Model: {coll.get(keys.MODEL_ID, '?')} {coll.get(keys.MODEL_VERSION, '')}")
        for label, photo in (("Check", False), ("vs photo", True)):
            scores = keys.check_scores(coll, photo=photo)
            if scores is not None:
                layout.label(text=f"{label}: SSIM {scores[0]:.3f}, PSNR {scores[1]:.1f} dB")
        if coll.name == context.scene.lap.last_collection:
            for text in split_warnings(context.scene.lap.warnings):
                layout.label(text=text, icon="ERROR")
        row = layout.row(align=True)
        row.operator("lap.render_check", icon="RENDER_STILL").collection = coll.name
        row.operator("lap.export_asset", icon="EXPORT").collection = coll.name
        row.operator("lap.remove_reconstruction", icon="TRASH").collection = coll.name


classes = (LAP_UL_photos, LAP_PT_reconstruct, LAP_PT_result)

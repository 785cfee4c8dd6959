"""``lap.render_check``: render the reconstruction from its camera and compare it with the model."""

from __future__ import annotations

import bpy
from bpy.props import IntProperty, StringProperty

from .. import keys, render_check
from ._common import require_collection, target_collection


class LAP_OT_render_check(bpy.types.Operator):
    """Render the face with Cycles from its camera and compare it with the model's own re-rendering
    and the photo (SSIM / PSNR in the face region)"""

    bl_idname = "lap.render_check"
    bl_label = "Check Render"

    collection: StringProperty(
        name="Collection",
        description="LAP collection to check (empty: the active object's, else the last one built)",
        options={"SKIP_SAVE"},
    )
    samples: IntProperty(name="Samples", default=render_check.DEFAULT_SAMPLES, min=1, max=4096)

    @classmethod
    def poll(cls, context):
        return context.scene is not None and target_collection(context) is not None

    def execute(self, context):
        coll = require_collection(self, context, "check")
        if coll is None:
            return {"CANCELLED"}
        try:
            result = render_check.check(coll, samples=self.samples)
        except render_check.RenderCheckError as e:
            self.report({"ERROR"}, str(e))
            return {"CANCELLED"}
        except RuntimeError as e:  # Cycles / render errors
            self.report({"ERROR"}, f"The check render failed ({e}); is Cycles enabled?")
            return {"CANCELLED"}
        keys.set_check_scores(coll, result.ssim_rerender, result.psnr_rerender)
        self.report(
            {"INFO"} if result.passed else {"WARNING"}, f"{result.summary()}; render: {result.render_path}"
        )
        return {"FINISHED"}


classes = (LAP_OT_render_check,)

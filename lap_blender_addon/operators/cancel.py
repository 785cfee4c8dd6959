"""``lap.cancel``: stop the running reconstruction; the scene is left as it was."""

from __future__ import annotations

import bpy

from .. import jobs


class LAP_OT_cancel(bpy.types.Operator):
    """Stop the running LAP Face reconstruction (nothing is added to the scene)"""

    bl_idname = "lap.cancel"
    bl_label = "Cancel"

    @classmethod
    def poll(cls, context):
        return jobs.current() is not None

    def execute(self, context):
        job = jobs.current()
        if job is None:
            self.report({"WARNING"}, "No LAP Face job is running")
            return {"CANCELLED"}
        job.cancel()
        self.report({"INFO"}, f"Cancelling {job.title}...")
        return {"FINISHED"}


classes = (LAP_OT_cancel,)

"""``lap.reconstruct``: photos -> a new collection with the face, its material, light and camera.

From a button (invoke) the model runs on a worker thread and the operator waits modally, so Blender
stays responsive and the outcome reaches the artist as a report.  From a script or in background mode
(execute) it runs to the end before returning.  Either way a finished reconstruction is one undo step;
a cancelled or failed one leaves the scene as it was.
"""

from __future__ import annotations

import bpy

from .. import api, jobs
from ._common import SettingsError, request_from_settings


def make_job(request: api.Request, scene_name: str) -> jobs.Job:
    def work(progress, cancel):
        return api.compute(request, progress=progress, cancel=cancel)

    def finish(computed):
        from lap_model.errors import LapError

        scene = bpy.data.scenes.get(scene_name)
        if scene is None:
            raise LapError(f"the scene '{scene_name}' was deleted while the model ran; nothing was built")
        collection = api.build(computed, scene)
        try:
            bpy.ops.ed.undo_push(message="LAP Face Reconstruction")
        except RuntimeError:
            pass  # no undo stack (e.g. background mode without undo)
        t = computed.timings
        warnings = computed.reconstruction.warnings
        text = f"Built '{collection.name}' in {sum(t.values()):.1f} s"
        if warnings:
            text += f" (warnings: {'; '.join(warnings)})"
        return text

    return jobs.Job("Reconstruction", work, finish)


class LAP_OT_reconstruct(bpy.types.Operator):
    """Reconstruct the target photo's face as a textured mesh, lit and framed like the photo"""

    bl_idname = "lap.reconstruct"
    bl_label = "Reconstruct Face"
    bl_options = {"REGISTER"}  # the finished job pushes its own undo step

    _job = None
    _timer = None

    @classmethod
    def poll(cls, context):
        return context.scene is not None and jobs.current() is None

    def _request(self, context):
        try:
            return request_from_settings(context)
        except SettingsError as e:
            self.report({"ERROR"}, str(e))
            return None

    def _report_outcome(self, job) -> set[str]:
        if job.state == jobs.DONE:
            self.report({"INFO"}, job.message)
            return {"FINISHED"}
        if job.state == jobs.CANCELLED:
            self.report({"WARNING"}, job.message)
        else:
            self.report({"ERROR"}, job.message)
        return {"CANCELLED"}

    def execute(self, context):
        request = self._request(context)
        if request is None:
            return {"CANCELLED"}
        if jobs.current() is not None:
            self.report({"ERROR"}, "A LAP Face job is already running; wait for it or press Cancel")
            return {"CANCELLED"}
        job = jobs.run(make_job(request, context.scene.name))
        return self._report_outcome(job)

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        request = self._request(context)
        if request is None:
            return {"CANCELLED"}
        try:
            self._job = jobs.start(make_job(request, context.scene.name))
        except RuntimeError:
            self.report({"ERROR"}, "A LAP Face job is already running; wait for it or press Cancel")
            return {"CANCELLED"}
        wm = context.window_manager
        self._timer = wm.event_timer_add(jobs.POLL_INTERVAL, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type != "TIMER" or not self._job.finished:
            return {"PASS_THROUGH"}
        context.window_manager.event_timer_remove(self._timer)
        return self._report_outcome(self._job)


classes = (LAP_OT_reconstruct,)

"""The sidebar panels, drawn into a stand-in layout (headless Blender has no real UILayout)."""

from types import SimpleNamespace

import bpy
from helpers import add_photo

from lap_blender_addon import jobs, panels


class FakeLayout:
    """Records what a panel draws; every sub-layout shares the same record."""

    def __init__(self, calls=None):
        self.calls = [] if calls is None else calls

    def _child(self, kind, **kw):
        self.calls.append((kind, (), kw))
        return FakeLayout(self.calls)

    def row(self, **kw):
        return self._child("row", **kw)

    def column(self, **kw):
        return self._child("column", **kw)

    def box(self):
        return self._child("box")

    def separator(self, **kw):
        self.calls.append(("separator", (), kw))

    def label(self, **kw):
        self.calls.append(("label", (), kw))

    def prop(self, data, name, **kw):
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self.calls.append(("prop", (data, name), {**kw, "enabled": getattr(self, "enabled", True)}))

    def operator(self, idname, **kw):
        module, op = idname.split(".")
        getattr(getattr(bpy.ops, module), op).get_rna_type()  # KeyError if it does not exist
        props = SimpleNamespace()
        self.calls.append(("operator", (idname,), {**kw, "props": props}))
        return props

    def template_list(self, *args, **kw):
        self.calls.append(("template_list", args, kw))

    def progress(self, **kw):
        self.calls.append(("progress", (), kw))

    # helpers for the assertions
    def of(self, kind):
        return [c for c in self.calls if c[0] == kind]

    def labels(self):
        return [c[2].get("text", "") for c in self.of("label")]

    def operators(self):
        return [c[1][0] for c in self.of("operator")]


def draw(panel_cls, context=None):
    layout = FakeLayout()
    panel_cls.draw(SimpleNamespace(layout=layout), context or bpy.context)
    return layout


def test_empty_panel(addon):
    layout = draw(panels.LAP_PT_reconstruct)
    tl = layout.of("template_list")[0]
    assert tl[1][0] == "LAP_UL_photos" and tl[1][3] == "photos" and tl[1][5] == "active_photo_index"
    assert {"lap.add_photos", "lap.remove_photo", "lap.clear_photos", "lap.reconstruct"} <= set(
        layout.operators()
    )
    drawn = {c[1][1] for c in layout.of("prop")}
    assert {"resolution", "mesh_density", "depth_scale", "collection_fit", "refine_steps", "device",
            "texture_source", "texture_size", "texture_denoise"} <= drawn  # fmt: skip
    assert not layout.of("progress")
    # with no photo the Reconstruct row is disabled
    result = draw(panels.LAP_PT_result)
    assert "No reconstruction yet" in result.labels()


def test_denoise_photos_is_greyed_out_for_the_model_texture(addon):
    def enabled(layout):
        return {c[1][1]: c[2]["enabled"] for c in layout.of("prop")}

    s = bpy.context.scene.lap
    assert enabled(draw(panels.LAP_PT_reconstruct))["texture_denoise"]
    s.texture_source = "MODEL"
    state = enabled(draw(panels.LAP_PT_reconstruct))
    assert not state["texture_denoise"] and state["texture_size"]  # the network albedo is resized too


def test_panel_after_a_reconstruction(prefs, astronaut_png):
    add_photo(astronaut_png)
    bpy.ops.lap.reconstruct()
    layout = draw(panels.LAP_PT_reconstruct)
    text = " ".join(layout.labels())
    assert "Aggregation weight: 1.000" in text and "Crop: (" in text
    assert any(label.startswith("Built 'LAP Face astronaut'") for label in layout.labels())
    result = draw(panels.LAP_PT_result)
    assert "LAP Face astronaut" in result.labels()
    ops = {c[1][0]: c[2]["props"] for c in result.of("operator")}
    assert ops["lap.render_check"].collection == "LAP Face astronaut"
    assert ops["lap.export_asset"].collection == "LAP Face astronaut"
    assert ops["lap.remove_reconstruction"].collection == "LAP Face astronaut"


def test_panel_while_running_shows_progress_and_cancel(addon):
    job = jobs.Job("Reconstruction", lambda p, c: None, lambda v: "")
    job.fraction, job.status = 0.4, "Running the model"
    jobs.reset(running=job)
    try:
        layout = draw(panels.LAP_PT_reconstruct)
    finally:
        jobs.reset()
    (progress,) = layout.of("progress")
    assert progress[2]["factor"] == 0.4 and progress[2]["text"] == "Running the model"
    assert "lap.cancel" in layout.operators() and "lap.reconstruct" not in layout.operators()


def test_photo_list_rows(addon, astronaut_png):
    photo = add_photo(astronaut_png)
    photo.has_result, photo.weight, photo.warnings = True, 0.25, "small face"
    layout = FakeLayout()
    panels.LAP_UL_photos.draw_item(None, bpy.context, layout, bpy.context.scene.lap, photo, 0, None, "", 0)
    assert "is_target" in {c[1][1] for c in layout.of("prop")}
    assert "astronaut.png" in layout.labels() and "0.25" in layout.labels()


def test_preferences_draw_and_defaults(addon):
    prefs = bpy.context.preferences.addons["lap_blender_addon"].preferences
    layout = FakeLayout()

    class Proxy:  # the real preferences, with a stand-in layout
        def __getattr__(self, name):
            return layout if name == "layout" else getattr(prefs, name)

    type(prefs).draw(Proxy(), bpy.context)
    assert {c[1][1] for c in layout.of("prop")} == {"weights_path", "default_device"}
    from lap_blender_addon.preferences import get_prefs

    prefs.weights_path = ""
    assert get_prefs().weights_path is None and get_prefs().default_device == "cpu"

"""Registering and unregistering leaves Blender as it was, and can be repeated."""

import bpy  # noqa: I001  (bpy first: it puts addon_utils on sys.path)
import addon_utils
import pytest

import lap_blender_addon

ALL_CLASSES = ("LAP_PG_settings", "LAP_PG_photo", "LAP_PT_reconstruct", "LAP_PT_result", "LAP_UL_photos")
OPERATORS = (
    "add_photos",
    "remove_photo",
    "clear_photos",
    "reconstruct",
    "cancel",
    "render_check",
    "export_asset",
    "remove_reconstruction",
)


def _registered() -> dict:
    return {
        "scene_lap": hasattr(bpy.types.Scene, "lap"),
        "classes": {name: _class_registered(name) for name in ALL_CLASSES},
        "ops": {op: hasattr(bpy.ops.lap, op) and _op_exists(op) for op in OPERATORS},
    }


def _class_registered(name: str) -> bool:
    import sys

    mod = sys.modules["lap_blender_addon"]
    for sub in (mod.properties, mod.panels):
        cls = getattr(sub, name, None)
        if cls is not None:
            return bool(cls.is_registered)
    raise AssertionError(name)


def _op_exists(op: str) -> bool:
    try:
        getattr(bpy.ops.lap, op).get_rna_type()
        return True
    except KeyError:
        return False


def test_register_unregister_round_trip(addon):
    assert _registered()["scene_lap"]
    assert all(_registered()["classes"].values())
    assert all(_registered()["ops"].values())
    for _ in range(2):
        addon_utils.disable("lap_blender_addon", default_set=True)
        state = _registered()
        assert not state["scene_lap"]
        assert not any(state["classes"].values())
        assert not any(state["ops"].values())
        addon_utils.enable("lap_blender_addon", default_set=True, handle_error=None)
        state = _registered()
        assert state["scene_lap"] and all(state["classes"].values()) and all(state["ops"].values())


def test_direct_register_call_also_round_trips(addon):
    addon_utils.disable("lap_blender_addon", default_set=True)
    lap_blender_addon.register()
    try:
        assert hasattr(bpy.types.Scene, "lap")
        assert bpy.context.scene.lap.resolution == "128"
    finally:
        lap_blender_addon.unregister()
    assert not hasattr(bpy.types.Scene, "lap")
    addon_utils.enable("lap_blender_addon", default_set=True, handle_error=None)


def test_enabling_does_not_import_torch_or_the_model():
    """Enabling the add-on at Blender start-up must stay cheap: lap_model (and PyTorch) load on first use."""
    import subprocess
    import sys

    code = (
        "import os, sys, tempfile; os.environ['BLENDER_USER_RESOURCES'] = tempfile.mkdtemp(); "
        f"sys.path.insert(0, {str(lap_blender_addon.__path__[0].rsplit('/', 1)[0])!r}); "
        "import bpy, addon_utils; addon_utils.enable('lap_blender_addon', default_set=True); "
        "print('TORCH', 'torch' in sys.modules, 'LAP_MODEL', 'lap_model.reconstruct' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "TORCH False LAP_MODEL False" in out.stdout, out.stdout + out.stderr


@pytest.mark.parametrize(
    "prop,default",
    [
        ("resolution", "128"),
        ("mesh_density", "FULL"),
        ("depth_scale", 1.0),
        ("refine_steps", 0),
        ("collection_fit", True),
        ("device", "DEFAULT"),
        ("detect", True),
    ],
)
def test_settings_defaults(addon, prop, default):
    assert getattr(bpy.context.scene.lap, prop) == default

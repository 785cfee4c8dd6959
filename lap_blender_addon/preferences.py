"""Add-on preferences: a weights file override and the default device."""

from __future__ import annotations

from dataclasses import dataclass

import bpy
from bpy.props import EnumProperty, StringProperty

ADDON_ID = __package__  # "lap_blender_addon" from a checkout, "bl_ext.<repo>.lap_face" as an extension

DEVICE_ITEMS = (
    ("cpu", "CPU", "Run the model on the CPU (always available)"),
    ("cuda", "CUDA GPU", "Run the model on an NVIDIA GPU (needs a CUDA build of PyTorch)"),
    ("mps", "Apple GPU", "Run the model on Apple silicon (Metal)"),
)


class LAP_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_ID

    weights_path: StringProperty(
        name="Weights File",
        description="A LAP Face .safetensors weights file to use instead of the shipped one (empty: shipped)",
        subtype="FILE_PATH",
    )
    default_device: EnumProperty(
        name="Default Device",
        description="Device used when a scene's Device is 'Preferences Default'",
        items=DEVICE_ITEMS,
        default="cpu",
    )

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "weights_path")
        layout.prop(self, "default_device")


@dataclass(frozen=True)
class Prefs:
    weights_path: str | None
    default_device: str


def get_prefs(context=None) -> Prefs:
    """The preferences as plain values (defaults when the add-on was registered without the add-on
    system, e.g. by calling ``register()`` from a script)."""
    context = context or bpy.context
    addon = context.preferences.addons.get(ADDON_ID)
    prefs = getattr(addon, "preferences", None) if addon is not None else None
    if prefs is None:
        return Prefs(None, "cpu")
    path = bpy.path.abspath(prefs.weights_path) if prefs.weights_path.strip() else None
    return Prefs(path, prefs.default_device)


classes = (LAP_AP_preferences,)

"""LAP Face for Blender: photos of a person -> a textured, lit, framed 3D face (LAP, CVPR 2021).

Only registration lives here; see docs/blender.md, section "Structure", for the other modules.
"""

import bpy

from . import jobs, operators, panels, preferences, properties
from .builders.images import compress_before_save

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(
    (*properties.classes, *preferences.classes, *operators.classes, *panels.classes)
)


def register():
    _register_classes()
    properties.register_properties()
    jobs.register()
    _remove_handler()
    bpy.app.handlers.save_pre.append(compress_before_save)


def unregister():
    _remove_handler()
    jobs.unregister()
    properties.unregister_properties()
    _unregister_classes()


def _remove_handler():
    """Our save handler, also one a reloaded module left (matched by name, not identity)."""
    for handler in list(bpy.app.handlers.save_pre):
        if getattr(handler, "__qualname__", None) == compress_before_save.__qualname__ and (
            getattr(handler, "__module__", None) == compress_before_save.__module__
        ):
            bpy.app.handlers.save_pre.remove(handler)

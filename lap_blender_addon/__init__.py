"""LAP Face for Blender: photos of a person -> a textured, lit, framed 3D face (LAP, CVPR 2021).

Only registration lives here; see docs/blender.md, section "Structure", for the other modules.
"""

import bpy

from . import jobs, operators, panels, preferences, properties

_register_classes, _unregister_classes = bpy.utils.register_classes_factory(
    (*properties.classes, *preferences.classes, *operators.classes, *panels.classes)
)


def register():
    _register_classes()
    properties.register_properties()
    jobs.register()


def unregister():
    jobs.unregister()
    properties.unregister_properties()
    _unregister_classes()

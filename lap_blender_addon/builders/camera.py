"""The camera at the predicted viewpoint with the model's field of view: rendering a square image from
it reproduces the photo crop's framing (the crop is its viewport background image)."""

from __future__ import annotations

import bpy
from mathutils import Matrix

from .. import geometry


def camera_object(name: str, rec, scale: float, crop: bpy.types.Image, created: list):
    """The camera object of ``rec`` (a ``lap_model.results.Reconstruction``); ``scale`` is mesh units
    per model unit, ``crop`` the photo crop shown behind the view."""
    rot_center = float(rec.rot_center_depth) * scale
    data = bpy.data.cameras.new(name)
    created.append(data)
    data.lens_unit = "FOV"
    data.sensor_fit = "VERTICAL"
    data.angle = geometry.blender_fov(rec.fov_deg, rec.resolution)
    data.clip_start = max(1e-4, 0.01 * rot_center)
    data.clip_end = 100.0 * rot_center
    bg = data.background_images.new()
    bg.image = crop
    bg.alpha = 0.5
    data.show_background_images = True
    obj = bpy.data.objects.new(name, data)
    created.append(obj)
    v = rec.view
    obj.matrix_world = Matrix(
        geometry.camera_matrix_world(v.rotation_deg, v.translation, rec.rot_center_depth, scale).tolist()
    )
    return obj

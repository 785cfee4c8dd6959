"""The sun: shining along the predicted light direction, strength pi * diffuse (Cycles: a sun of
strength E lights a white diffuse surface facing it to E / pi)."""

from __future__ import annotations

import math

import bpy
import numpy as np
from mathutils import Matrix, Vector

from .. import geometry

SUN_ANGLE_DEG = 0.5  # nearly a point at infinity, like the model's directional light
SUN_DISTANCE = 4.0  # in rotation-centre depths: only where the sun is drawn, a sun lights from infinity


def sun_rotation(direction_world) -> Matrix:
    """Rotation of a sun (shining along its local -Z) lit from ``direction_world`` (surface to light)."""
    return (-Vector(direction_world)).to_track_quat("-Z", "Y").to_matrix().to_4x4()


def sun_object(name: str, light, rot_center: float, created: list):
    """The sun object of ``light`` (a ``lap_model.results.Light``); ``rot_center`` in mesh units."""
    direction = geometry.direction_to_world(light.direction)
    direction /= np.linalg.norm(direction)
    data = bpy.data.lights.new(name, type="SUN")
    created.append(data)
    data.energy = math.pi * float(light.diffuse)
    data.angle = math.radians(SUN_ANGLE_DEG)
    obj = bpy.data.objects.new(name, data)
    created.append(obj)
    obj.matrix_world = Matrix.Translation(Vector(direction) * (SUN_DISTANCE * rot_center)) @ sun_rotation(
        direction
    )
    return obj

"""The one camera of LAP Face, in plain numpy: pinhole, pose and framing (Unsup3D's convention).

Camera space: the camera sits at the origin looking down +Z, +X is image right, +Y is image down.  A
square image of ``size`` pixels has focal length ``f = (size - 1) / (2 tan(fov / 2))`` and centre
``c = (size - 1) / 2``, so pixel (u, v) at depth z is the point ``((u - c) z / f, (v - c) z / f, z)``.
Pixel coordinates are those of pixel centres (u = 0 is the centre of the first column), so the centres
of the first and last pixel lie at +-fov/2.

Pose: a canonical point ``p`` is seen in a photo at ``p' = R (p - o) + o + T`` with
``o = (0, 0, rot_center_depth)`` and ``R = Rz(roll) Ry(yaw) Rx(pitch)`` for the angles (pitch, yaw, roll)
in degrees (positive yaw turns the nose toward image left, positive pitch toward image bottom).

The constants come from :class:`lap_model.config.RendererConfig`, the model's own; the torch renderer
(:mod:`lap_model.renderer.camera`) is the differentiable twin of this module and uses its focal length.

Framing (the crop rule the synthetic faces are rendered with and photos are cropped to): in the
canonical view the face oval, MediaPipe landmarks 234 to 454, spans ``FRAMING_OVAL_WIDTH`` of the
pixel-centre span S - 1, centred, with the midpoint of the eyes ``FRAMING_EYE_HEIGHT`` of S - 1 from
the top.  :func:`frame_identity` puts a neutral head (MediaPipe's canonical mesh or a synthetic
identity, template units) into that framing at ``FACE_DEPTH``.
"""

from __future__ import annotations

import math

import numpy as np

from . import face_mesh as lm
from .config import RendererConfig

_RENDERER = RendererConfig()
FOV_DEG: float = _RENDERER.fov_deg  # full field of view, degrees
ROT_CENTER_DEPTH: float = _RENDERER.rot_center_depth  # poses rotate about (0, 0, ROT_CENTER_DEPTH)
BORDER_DEPTH: float = _RENDERER.border_depth  # depth of the canonical map's border (and outside the face)

FRAMING_OVAL_LANDMARKS = (lm.RIGHT_CHEEK_EDGE, lm.LEFT_CHEEK_EDGE)  # 234, 454: the face's widest points
FRAMING_OVAL_WIDTH = 0.75  # the oval's share of the pixel-centre span S - 1
FRAMING_EYE_HEIGHT = 0.40  # eye midpoint, from the top, as a fraction of S - 1
FACE_DEPTH = 1.0  # depth of the template's z = 0 plane (through the cheeks, just in front of the ears)


def tan_half_fov(fov_deg: float = FOV_DEG) -> float:
    """tan(fov / 2): half the frame's width at unit depth."""
    return math.tan(math.radians(fov_deg) / 2)


def focal_length(size: int, fov_deg: float = FOV_DEG) -> float:
    """Focal length in pixels of a ``size`` x ``size`` image: (size - 1) / (2 tan(fov / 2))."""
    return (size - 1) / (2 * tan_half_fov(fov_deg))


def principal_point(size: int) -> float:
    """Image centre in pixel-centre coordinates: (size - 1) / 2 on both axes."""
    return (size - 1) / 2


def rotation_matrix(rotation_deg) -> np.ndarray:
    """R = Rz(roll) @ Ry(yaw) @ Rx(pitch) for angles (pitch, yaw, roll) in degrees.  Returns (3, 3)."""
    a, b, g = np.radians(np.asarray(rotation_deg, np.float64))
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(g), -np.sin(g), 0], [np.sin(g), np.cos(g), 0], [0, 0, 1]])
    return rz @ ry @ rx


def rotation_centre(rot_center_depth: float = ROT_CENTER_DEPTH) -> np.ndarray:
    """The point o = (0, 0, rot_center_depth) poses rotate about."""
    return np.array([0.0, 0.0, rot_center_depth])


def view_transform(
    points, rotation_deg, translation, rot_center_depth: float = ROT_CENTER_DEPTH
) -> np.ndarray:
    """Canonical -> photo view of (..., 3) points: p' = R (p - o) + o + T."""
    o = rotation_centre(rot_center_depth)
    moved = (np.asarray(points) - o) @ rotation_matrix(rotation_deg).T
    return moved + o + np.asarray(translation, np.float64)


def inverse_view_transform(
    points, rotation_deg, translation, rot_center_depth: float = ROT_CENTER_DEPTH
) -> np.ndarray:
    """Photo view -> canonical, the inverse of :func:`view_transform`: p = R^T (p' - T - o) + o."""
    o = rotation_centre(rot_center_depth)
    moved = np.asarray(points) - np.asarray(translation, np.float64) - o
    return moved @ rotation_matrix(rotation_deg) + o


def project(points, size: int, fov_deg: float = FOV_DEG) -> np.ndarray:
    """(..., 3) camera points (z > 0) -> (..., 2) pixel-centre coordinates (u, v) in a ``size`` image."""
    points = np.asarray(points)
    return points[..., :2] / points[..., 2:3] * focal_length(size, fov_deg) + principal_point(size)


def back_project(depth: np.ndarray, fov_deg: float = FOV_DEG) -> np.ndarray:
    """(S, S) depth map -> (S, S, 3) camera points of the pixel centres (float64)."""
    size = depth.shape[0]
    c, f = principal_point(size), focal_length(size, fov_deg)
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    z = np.asarray(depth, np.float64)
    return np.stack([(u - c) / f * z, (v - c) / f * z, z], axis=-1)


def pixels_to_points(uv, depth, size: int, fov_deg: float = FOV_DEG) -> np.ndarray:
    """Pixels (..., 2) at depths (...) -> camera points (..., 3); the inverse of :func:`project`."""
    c, f = principal_point(size), focal_length(size, fov_deg)
    z = np.asarray(depth, np.float64)
    xy = (np.asarray(uv, np.float64) - c) / f * z[..., None]
    return np.concatenate([xy, z[..., None]], axis=-1)



def frame_identity(positions: np.ndarray) -> tuple[float, np.ndarray]:
    """Scale and offset that put a neutral head (template units: cm, y up, z toward the viewer) into
    the canonical framing: ``p_cam = offset + scale * (x, -y, -z)``."""
    half_tan = tan_half_fov()
    width_target = FRAMING_OVAL_WIDTH * 2 * half_tan  # in tan units: u_n = x / z
    eye_target = (FRAMING_EYE_HEIGHT - 0.5) * 2 * half_tan
    a, b = positions[lm.RIGHT_CHEEK_EDGE], positions[lm.LEFT_CHEEK_EDGE]
    eyes = positions[list(lm.RIGHT_EYE) + list(lm.LEFT_EYE)].mean(axis=0)
    scale, x_off, y_off = 0.0087, 0.0, 0.0
    for _ in range(6):  # fixed point: perspective makes the projected width depend on the scale
        za, zb = FACE_DEPTH - scale * a[2], FACE_DEPTH - scale * b[2]
        width = (scale * b[0] + x_off) / zb - (scale * a[0] + x_off) / za
        scale *= width_target / width
        za, zb = FACE_DEPTH - scale * a[2], FACE_DEPTH - scale * b[2]
        x_off = -(scale * a[0] / za + scale * b[0] / zb) / (1 / za + 1 / zb)
        y_off = eye_target * (FACE_DEPTH - scale * eyes[2]) + scale * eyes[1]
    return float(scale), np.array([x_off, y_off, FACE_DEPTH])

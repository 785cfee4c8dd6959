"""The model's camera convention turned into Blender's, in plain numpy (no bpy: unit-testable anywhere).

Model (:mod:`lap_model.camera`, whose pinhole, rotation and view transform this module uses, imported
inside the functions so that the add-on registers even where lap_model is missing): camera at the
origin looking down +Z, x right, y down.  The canonical
depth and albedo live in the canonical camera's frame; the view maps a canonical point ``p`` to the
target photo's camera as ``p' = R (p - o) + o + T`` with ``R = Rz Ry Rx`` and ``o = (0, 0, rot_center)``.
The light direction is in the canonical frame and points from the surface to the light.

Blender world frame used by LAP Face: the canonical rotation centre ``o`` is the world origin, the face
looks along -Y (towards the front view, numpad 1), +Z is up and +X is the face's left (image right):

    world = M (p - o),   M = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]     (x, y, z) -> (x, z, -y)

A Blender camera looks down its local -Z with +Y up, i.e. its local axes are the model camera's
(x, -y, -z): ``F = diag(1, -1, -1)``.  So the target camera's world matrix is

    rotation = M R^T F,   location = M R^T (-(T + o))

(everything in the mesh's units: ``o`` and ``T`` are multiplied by the mesh scale).
"""

from __future__ import annotations

import math

import numpy as np

M_MODEL_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
F_BLENDER_CAMERA = np.diag([1.0, -1.0, -1.0])


def model_to_world(points, rot_center: float) -> np.ndarray:
    """(..., 3) canonical-camera points (already in mesh units) -> Blender world coordinates."""
    p = np.asarray(points, dtype=np.float64) - np.array([0.0, 0.0, rot_center])
    return p @ M_MODEL_TO_WORLD.T


def direction_to_world(direction) -> np.ndarray:
    """A direction in the canonical camera frame -> Blender world (no translation)."""
    return M_MODEL_TO_WORLD @ np.asarray(direction, dtype=np.float64)


def direction_to_world_many(directions) -> np.ndarray:
    """(..., 3) directions in the canonical camera frame -> Blender world."""
    return np.asarray(directions, dtype=np.float64) @ M_MODEL_TO_WORLD.T


def camera_matrix_world(rotation_deg, translation, rot_center: float, scale: float) -> np.ndarray:
    """4x4 world matrix of a Blender camera at the target photo's viewpoint (see the module docstring).

    ``translation`` and ``rot_center`` are in model units; ``scale`` is the mesh's scale (mesh units per
    model unit)."""
    from lap_model import camera  # lazily: the add-on registers without lap_model

    r = camera.rotation_matrix(rotation_deg)
    o = np.array([0.0, 0.0, rot_center]) * scale
    t = np.asarray(translation, dtype=np.float64) * scale
    out = np.eye(4)
    out[:3, :3] = M_MODEL_TO_WORLD @ r.T @ F_BLENDER_CAMERA
    out[:3, 3] = M_MODEL_TO_WORLD @ r.T @ (-(t + o))
    return out


def blender_fov(fov_deg: float, size: int) -> float:
    """Blender's camera angle (radians) that reproduces the model's framing at ``size`` pixels.

    The model puts the centres of the first and last pixel at +-fov/2 (f = (S - 1) / (2 tan(fov/2)));
    Blender's angle spans the outer pixel edges, half a pixel further on each side."""
    from lap_model import camera  # lazily: the add-on registers without lap_model

    return 2.0 * math.atan(size / 2.0 / camera.focal_length(size, fov_deg))


def project_to_view(
    points: np.ndarray, rotation_deg, translation, rot_center: float, fov_deg: float, size: int
):
    """Canonical points (model units) -> pixel coordinates (u, v) and depth in the target view."""
    from lap_model import camera  # lazily: the add-on registers without lap_model

    moved = camera.view_transform(points, rotation_deg, translation, rot_center)
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = camera.project(moved, size, fov_deg)
    return uv[..., 0], uv[..., 1], moved[..., 2]


def canonical_mask(
    depth, mask_view, rotation_deg, translation, rot_center: float, fov_deg: float
) -> np.ndarray:
    """Which canonical depth pixels belong to the face: those that the view sends into ``mask_view``
    (the face region of the target photo).  Returns an (R, R) bool map."""
    from lap_model import camera  # lazily: the add-on registers without lap_model

    depth = np.asarray(depth, dtype=np.float64)
    size = depth.shape[0]
    valid = np.isfinite(depth) & (depth > 0)
    points = camera.back_project(np.where(valid, depth, 1.0), fov_deg)
    u, v, z = project_to_view(points, rotation_deg, translation, rot_center, fov_deg, mask_view.shape[0])
    ui, vi = np.rint(u), np.rint(v)
    inside = valid & (z > 0) & np.isfinite(ui) & np.isfinite(vi)
    inside &= (ui >= 0) & (ui < mask_view.shape[1]) & (vi >= 0) & (vi < mask_view.shape[0])
    out = np.zeros((size, size), dtype=bool)
    rows, cols = np.nonzero(inside)
    out[rows, cols] = np.asarray(mask_view, dtype=bool)[
        vi[rows, cols].astype(int), ui[rows, cols].astype(int)
    ]
    return out


def scale_relief(depth: np.ndarray, mask: np.ndarray, depth_scale: float) -> np.ndarray:
    """Exaggerate or flatten the relief about the median depth of the face (``mask``)."""
    depth = np.asarray(depth, dtype=np.float32)
    if depth_scale == 1.0:
        return depth
    valid = mask & np.isfinite(depth)
    median = float(np.median(depth[valid])) if valid.any() else float(np.nanmedian(depth))
    return (median + (depth - median) * depth_scale).astype(np.float32)


def tangent_normal_map(depth: np.ndarray, normals: np.ndarray, fov_deg: float, step: int) -> np.ndarray:
    """A tangent-space normal map (R, R, 3) in [0, 1] (OpenGL convention, +Y = up in the UV) of the
    model's ``normals`` relative to the surface a mesh of density ``step`` can carry.

    The base surface is the depth map box-filtered over ``step`` pixels (what a mesh with every step-th
    vertex approximates); its frame is T along image right (+U), B along image up (+V), N towards the
    camera, as MikkTSpace gives for the grid.  At ``step`` 1 the map is nearly flat (0.5, 0.5, 1)."""
    from lap_model import camera  # lazily: the add-on registers without lap_model

    size = depth.shape[0]
    base = np.asarray(depth, dtype=np.float64)
    if step > 1:
        k = step | 1  # odd box
        pad = k // 2
        padded = np.pad(base, pad, mode="edge")
        csum = padded.cumsum(0).cumsum(1)
        csum = np.pad(csum, ((1, 0), (1, 0)))
        base = (csum[k:, k:] - csum[:-k, k:] - csum[k:, :-k] + csum[:-k, :-k]) / (k * k)
        base = base[:size, :size]
    points = camera.back_project(base, fov_deg)
    du = np.gradient(points, axis=1)  # towards image right
    dv = -np.gradient(points, axis=0)  # towards image up (UV +V)
    n = np.cross(du, dv)  # towards the camera (negative z), like the model's normals
    n /= np.linalg.norm(n, axis=-1, keepdims=True) + 1e-12
    t = du - (du * n).sum(-1, keepdims=True) * n
    t /= np.linalg.norm(t, axis=-1, keepdims=True) + 1e-12
    b = np.cross(n, t)  # completes a right-handed (T, B, N)
    # Make B point along +V (image up): flip if needed (the handedness MikkTSpace stores as the sign).
    sign = np.sign((b * dv).sum(-1, keepdims=True))
    sign[sign == 0] = 1
    b *= sign
    m = np.asarray(normals, dtype=np.float64)
    ts = np.stack([(m * t).sum(-1), (m * b).sum(-1), (m * n).sum(-1)], axis=-1)
    ts /= np.linalg.norm(ts, axis=-1, keepdims=True) + 1e-12
    return ((ts + 1.0) / 2.0).astype(np.float32)

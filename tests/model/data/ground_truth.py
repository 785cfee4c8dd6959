"""Checks of a generator's ground truth shared by the generators' tests (imported by file name)."""

import numpy as np

from lap_model.camera import focal_length


def normal_angles_to_the_depth(photo) -> np.ndarray:
    """Degrees between each face pixel's ground-truth normal and the normal of the depth map by finite
    differences (the independent route), where both exist."""
    size = photo.depth_view.shape[0]
    f, c = focal_length(size), (size - 1) / 2
    v, u = np.mgrid[0:size, 0:size].astype(float)
    z = photo.depth_view
    pts = np.stack([(u - c) / f * z, (v - c) / f * z, z], axis=-1)
    dx, dy = pts[1:-1, 2:] - pts[1:-1, :-2], pts[2:, 1:-1] - pts[:-2, 1:-1]
    from_depth = np.cross(dy, dx)
    from_depth /= np.linalg.norm(from_depth, axis=-1, keepdims=True)
    inner = photo.normals[1:-1, 1:-1]
    ok = np.all(np.isfinite(from_depth), axis=-1)
    return np.degrees(np.arccos(np.clip(np.sum(from_depth[ok] * inner[ok], axis=-1), -1, 1)))

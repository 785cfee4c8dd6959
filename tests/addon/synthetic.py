"""Hand-made Reconstructions (the real lap_model dataclasses) with a known answer, for scene tests.

A smooth ellipsoidal face of depth d(u, v) in the model's camera, a patterned albedo, a given light and
view.  For the frontal view (rotation 0, translation 0) the model's re-rendering is simply
albedo * (ambient + diffuse * max(0, n . L)) at the same pixel, computed here in numpy exactly as the
model's shading does (normals from central differences of the back-projected points).
"""

from __future__ import annotations

import numpy as np

from lap_model.results import Crop, Light, Reconstruction, View

FOV = 10.0
ROT_CENTER = 1.0


def back_project(depth, fov_deg=FOV):
    size = depth.shape[0]
    c = (size - 1) / 2
    f = (size - 1) / (2 * np.tan(np.radians(fov_deg) / 2))
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    return np.stack([(u - c) / f * depth, (v - c) / f * depth, depth], axis=-1)


def normals_of(depth, fov_deg=FOV):
    p = back_project(depth.astype(np.float64), fov_deg)
    du = p[1:-1, 2:] - p[1:-1, :-2]
    dv = p[2:, 1:-1] - p[:-2, 1:-1]
    inner = np.cross(dv, du)
    n = np.zeros(depth.shape + (3,))
    n[..., 2] = -1.0
    n[1:-1, 1:-1] = inner
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def face_depth(size: int) -> np.ndarray:
    """A smooth bump: an ellipsoid cap in front of a background plane at depth 1.05."""
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    x, y = (u - (size - 1) / 2) / (size / 2), (v - (size - 1) / 2) / (size / 2)
    r2 = (x / 0.75) ** 2 + (y / 0.9) ** 2
    cap = np.sqrt(np.clip(1 - r2, 0, None))
    return (1.05 - 0.06 * cap).astype(np.float32)


def pattern_albedo(size: int) -> np.ndarray:
    v, u = np.mgrid[0:size, 0:size].astype(np.float64) / size
    return np.stack([0.35 + 0.3 * u, 0.3 + 0.4 * v, 0.5 + 0.2 * np.sin(6 * u) * np.cos(5 * v)], -1).astype(
        np.float32
    )


def make_reconstruction(
    size=64,
    light_dir=(-0.3, -0.4, -0.866),
    ambient=0.4,
    diffuse=0.6,
    rotation=(0.0, 0.0, 0.0),
    translation=(0.0, 0.0, 0.0),
    n_photos=2,
) -> Reconstruction:
    depth = face_depth(size)
    albedo = pattern_albedo(size)
    normal = normals_of(depth)
    L = np.asarray(light_dir, dtype=np.float64)
    L = L / np.linalg.norm(L)
    shading = ambient + diffuse * np.clip((normal * L).sum(-1), 0, None)
    rerender = np.clip(albedo * shading[..., None], 0, 1).astype(np.float32)
    mask = np.ones((size, size), dtype=bool)
    crops = tuple(
        Crop(
            path=f"<array {i}>",
            box=(10 * i, 20, 10 * i + 100, 120),
            original_size=(200, 200),
            crop_to_original=np.eye(3),
            detected=True,
            warnings=("small face",) if i == 1 else (),
        )
        for i in range(n_photos)
    )
    weights = np.full(n_photos, 1.0 / n_photos, dtype=np.float32)
    return Reconstruction(
        resolution=size,
        canonical_depth=depth,
        canonical_albedo=albedo,
        depth=depth,
        albedo=albedo,
        normal=normal.astype(np.float32),
        confidence=np.ones((size, size), np.float32),
        light=Light(ambient, diffuse, tuple(float(x) for x in L)),
        view=View(tuple(float(x) for x in rotation), tuple(float(x) for x in translation)),
        depth_view=depth,
        mask_view=mask,
        rerender=rerender,
        shading=shading.astype(np.float32),
        image=rerender,
        photo_weights=weights,
        target_index=0,
        crops=crops,
        fov_deg=FOV,
        rot_center_depth=ROT_CENTER,
        model_id="synthetic",
        model_version="0",
        warnings=(),
    )

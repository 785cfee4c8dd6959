"""Synthetic reconstructions of ICT heads with a known identity and expression (for the head tests).

The head (template identity ``alpha``, ARKit weights ``beta``) is placed in front of a crop camera,
its 468 MediaPipe landmarks projected into crop pixels (the ``landmarks_crop`` MediaPipe would give),
and the landmark prior's framing carries every vertex into the canonical frame, where the depth and
the face mask are z-buffered: exactly what LAP's depth would be if it were perfect.
"""

from __future__ import annotations

import numpy as np

from lap_model import camera
from lap_model.config import RendererConfig
from lap_model.head.build import canonical_to_camera
from lap_model.head.correspondence import sample
from lap_model.head.fit import vertices
from lap_model.head.template import NARROW_FACE_VERTICES, SKIN_PARTS, load_template
from lap_model.prior import PRIOR_SIZE, frame_landmarks
from lap_model.raster import rasterize
from lap_model.results import Crop, Light, Reconstruction, View

FOV, ROT_CENTER = 10.0, 1.0


def crop_points(head: np.ndarray, size: int, yaw_deg: float = 0.0) -> np.ndarray:
    """(V, 3) template-frame points -> crop pixel-3D (u, v, w) at ``size`` (w: depth in pixels)."""
    yaw = np.radians(yaw_deg)
    turn = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    cam = (head - head[:NARROW_FACE_VERTICES].mean(0)) @ turn.T * np.array([1, -1, -1]) * 0.0087
    cam[:, 2] += ROT_CENTER
    f, c = camera.focal_length(size, FOV), (size - 1) / 2
    u, v = f * cam[:, 0] / cam[:, 2] + c, f * cam[:, 1] / cam[:, 2] + c
    return np.stack([u, v, (cam[:, 2] - ROT_CENTER) * f], 1)


def canonical_points(points: np.ndarray, size: int) -> np.ndarray:
    """Crop pixel-3D points -> canonical pixel-3D at the prior's size, by the landmark framing."""
    scaled = points * (PRIOR_SIZE / size)
    tri, bary = load_template().mediapipe_triangles, load_template().mediapipe_barycentric
    alignment = frame_landmarks(sample(scaled, tri, bary))
    c0 = np.array([(PRIOR_SIZE - 1) / 2, (PRIOR_SIZE - 1) / 2, 0.0])
    return (scaled - alignment.centre) / alignment.scale @ alignment.rotation + c0


def zbuffer(cam: np.ndarray, tris: np.ndarray, size: int):
    f, c = camera.focal_length(size, FOV), (size - 1) / 2
    px = np.stack([f * cam[:, 0] / cam[:, 2] + c, f * cam[:, 1] / cam[:, 2] + c], 1)
    frags = rasterize(px, cam[:, 2], tris, size, cull=0)
    return np.where(frags.covered, frags.depth, np.nan).astype(np.float32), frags.covered


def pattern(size: int) -> np.ndarray:
    v, u = np.mgrid[0:size, 0:size] / size
    return np.stack([0.5 + 0.3 * u, 0.4 + 0.2 * v, 0.35 + 0.1 * np.sin(9 * u)], -1).astype(np.float32)


def synthetic_reconstruction(alpha, beta, size: int = 64, yaw_deg: float = 0.0,
                             seen_parts=SKIN_PARTS) -> Reconstruction:  # fmt: skip
    """A :class:`Reconstruction` whose depth, face mask and landmarks are those of the ICT head
    (its depth that of the ``seen_parts``: the skin, or also the eyeballs and teeth)."""
    template = load_template()
    head = vertices(template, np.asarray(alpha, float), np.asarray(beta, float))
    points = crop_points(head, size, yaw_deg)
    marks = sample(points, template.mediapipe_triangles, template.mediapipe_barycentric)
    canon = canonical_to_camera(canonical_points(points, size), FOV, ROT_CENTER)
    depth, _ = zbuffer(canon, template.triangles(tuple(seen_parts)), size)
    _, face = zbuffer(canon, template.triangles(("face",)), size)
    crop = Crop("<synthetic>", (0, 0, size, size), (size, size), np.eye(3), True,
                landmarks=np.concatenate([marks, marks[:10]]).astype(np.float32),
                landmarks_crop=np.concatenate([marks, marks[:10]]).astype(np.float32))  # fmt: skip
    grey = np.full((size, size, 3), 0.5, np.float32)
    return Reconstruction(
        resolution=size, canonical_depth=np.nan_to_num(depth, nan=1.1), canonical_albedo=pattern(size),
        depth=np.nan_to_num(depth, nan=1.1), albedo=pattern(size),
        normal=np.zeros((size, size, 3), np.float32),
        confidence=np.ones((size, size), np.float32), light=Light(0.5, 0.5, (0.0, 0.0, -1.0)),
        view=View((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), depth_view=depth, mask_view=np.isfinite(depth),
        rerender=grey, shading=np.ones((size, size), np.float32), image=grey,
        photo_weights=np.ones(1, np.float32), target_index=0, crops=(crop,), fov_deg=FOV,
        rot_center_depth=ROT_CENTER, model_id="synthetic", model_version="0", face_mask=face,
        face_mask_view=face, texture=pattern(4 * size), texture_source="photos",
    )  # fmt: skip


def random_person(seed: int, expression: dict[str, float] | None = None):
    """(alpha (100,), beta (51,)) of a random ICT identity and the given ARKit weights."""
    from lap_model.head.arkit import shape_key_names

    rng = np.random.default_rng(seed)
    beta = np.zeros(len(shape_key_names()))
    for name, weight in (expression or {}).items():
        beta[shape_key_names().index(name)] = weight
    return rng.normal(size=100), beta


def renderer_config() -> RendererConfig:
    return RendererConfig(fov_deg=FOV, rot_center_depth=ROT_CENTER)

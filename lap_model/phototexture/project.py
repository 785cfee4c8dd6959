"""One photo into the texture's UV space: where each texel lands in the photo, its colour there
(sampled from the original image at its own resolution), de-lit, and how much to trust it.

Everything follows the renderer's conventions (``lap_model.results``): a texel's canonical point p is
seen in photo i at p' = R (p - o) + o + T (the photo's predicted view), projected by the model's camera
at the reconstruction's resolution R; ``Crop.crop_to_original`` takes that crop pixel to the original.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from ..config import RendererConfig
from ..renderer import light_from_raw, rasterize_depth, view_to_rt

ANGLE_POWER = 2.0  # view-angle weight cos^p between the texel's normal and the ray to the camera
MIN_SHADING = 0.05  # de-lighting divides by the shading clamped to at least this
VISIBILITY_TOLERANCE = 4e-3  # model units: a texel this far behind the z-buffer still counts as seen
MIN_CONFIDENCE_SIGMA = 1e-3


@dataclass(frozen=True)
class Surface:
    """The surface every photo is projected from, canonical camera space: points and normals (G, G, 3)
    on the geometry grid, a coarse grid of points for the z-buffer, and the texture size T.

    The surface is a bicubic upsample of the R-pixel depth, so everything geometric (where a texel
    lands in a photo, its shading, its weight) is smooth: it is computed on the geometry grid G and
    interpolated to the T texels; only the photo's colours are sampled per texel."""

    points: np.ndarray
    normals: np.ndarray
    coarse_points: np.ndarray
    resolution: int  # R: the camera the views and crops are expressed at
    fov_deg: float
    size: int  # T, the texture's side


@dataclass(frozen=True)
class PhotoSample:
    albedo: np.ndarray  # (T, T, 3) float32 in [0, 1], the photo de-lit by its predicted shading
    weight: np.ndarray  # (T, T) float32 >= 0: visibility * cos^p * confidence
    shading: np.ndarray  # (T, T) float32, the photo's predicted shading of the surface


def rotation_translation(view_raw: torch.Tensor, cfg: RendererConfig) -> tuple[np.ndarray, np.ndarray]:
    rot, trans = view_to_rt(view_raw.detach().double().reshape(1, 6).cpu(), cfg)
    return rot[0].numpy(), trans[0].numpy()


def to_view(points: np.ndarray, rot: np.ndarray, trans: np.ndarray, rot_center: float) -> np.ndarray:
    """Canonical -> view points, p' = R (p - o) + o + T (renderer.camera.transform_points in numpy)."""
    o = np.array([0.0, 0.0, rot_center], dtype=np.float32)
    return (points - o) @ rot.T.astype(np.float32) + o + trans.astype(np.float32)


def project(points_view: np.ndarray, resolution: int, fov_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(.., 3) view points -> pixel coordinates (.., 2) in the crop at ``resolution``, and depth."""
    f = (resolution - 1) / (2.0 * np.tan(np.radians(fov_deg) / 2.0))
    c = (resolution - 1) / 2.0
    z = points_view[..., 2]
    return points_view[..., :2] / z[..., None] * f + c, z


def shading_map(normals: np.ndarray, light_raw: torch.Tensor, cfg: RendererConfig) -> np.ndarray:
    """ambient + diffuse * max(0, n . l) of the (T, T, 3) normals under one photo's predicted light."""
    ambient, diffuse, direction = light_from_raw(light_raw.detach().double().reshape(1, 4).cpu(), cfg)
    cosine = np.maximum(normals @ direction[0].numpy().astype(np.float32), 0.0)
    return (float(ambient[0, 0]) + float(diffuse[0, 0]) * cosine).astype(np.float32)


def _remap(image: np.ndarray, uv: np.ndarray, border=cv2.BORDER_REPLICATE) -> np.ndarray:
    return cv2.remap(image, uv[..., 0].astype(np.float32), uv[..., 1].astype(np.float32),
                     cv2.INTER_LINEAR, borderMode=border)


def visibility(surface: Surface, rot, trans, cfg: RendererConfig, uv: np.ndarray, z: np.ndarray):
    """Texels not hidden behind another part of the face: z-test against the photo's z-buffer of the
    coarse surface, rendered at the crop's resolution."""
    coarse = to_view(surface.coarse_points, rot, trans, cfg.rot_center_depth)
    with torch.no_grad():
        zbuf, hit = rasterize_depth(torch.from_numpy(coarse[None]), surface.fov_deg, surface.resolution)
    far = np.float32(cfg.max_depth * 10)
    zbuf = np.where(hit[0].numpy(), zbuf[0].numpy(), far).astype(np.float32)
    # The nearest of the 3 x 3 neighbours: conservative at silhouettes, where background lies behind.
    zmin = cv2.erode(zbuf, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    seen = _remap(zmin, uv, border=cv2.BORDER_CONSTANT)
    return (z <= seen + VISIBILITY_TOLERANCE) & (seen < far * 0.5)


def confidence_weight(sigma: np.ndarray, uv: np.ndarray, resolution: int) -> np.ndarray:
    """min(1, median sigma / sigma) of the photo's confidence map (its own 64 px view frame) at each texel.

    Bounded above: the confidence net learns sigma -> 0 on the background, where 1 / sigma would win."""
    size = sigma.shape[0]
    uv_small = (uv + 0.5) * (size / resolution) - 0.5
    sigma = np.maximum(sigma.astype(np.float32), MIN_CONFIDENCE_SIGMA)
    s = _remap(sigma, uv_small)
    return np.minimum(1.0, float(np.median(sigma)) / s)


def _photo_source(photo, uv: np.ndarray, resolution: int, texel_per_crop_px: float):
    """(image, coordinates in it) to sample: the original photo at its own resolution when kept, else
    the crop.  A much finer original is first area-downscaled to about one pixel per texel."""
    image = getattr(photo, "image", None)
    if image is None:
        return photo.crop, uv
    m = np.asarray(photo.info.crop_to_original, dtype=np.float64)
    xy = uv * m[0, 0] + m[:2, 2].astype(np.float32)
    footprint = m[0, 0] / max(texel_per_crop_px, 1e-6)  # original pixels per texel
    factor = int(footprint // 1.5) if footprint >= 3.0 else 1
    if factor > 1:
        h, w = image.shape[:2]
        image = cv2.resize(image, (max(1, w // factor), max(1, h // factor)), interpolation=cv2.INTER_AREA)
        xy = (xy + 0.5) * (image.shape[1] / w) - 0.5
    return image, xy.astype(np.float32)


def _to_texels(values: np.ndarray, size: int) -> np.ndarray:
    if values.shape[0] == size:
        return values
    return cv2.resize(np.ascontiguousarray(values), (size, size), interpolation=cv2.INTER_LINEAR)


def sample_photo(surface: Surface, photo, view_raw, light_raw, sigma, cfg: RendererConfig) -> PhotoSample:
    """Project one photo into the texture (see the module docstring)."""
    rot, trans = rotation_translation(view_raw, cfg)
    points_view = to_view(surface.points, rot, trans, cfg.rot_center_depth)
    uv, z = project(points_view, surface.resolution, surface.fov_deg)
    normals_view = surface.normals @ rot.T.astype(np.float32)
    cosine = np.maximum(-(normals_view * points_view).sum(-1) / np.sqrt((points_view**2).sum(-1)), 0.0)
    seen = visibility(surface, rot, trans, cfg, uv, z) & (z > 0)
    weight = seen * cosine**ANGLE_POWER * confidence_weight(sigma, uv, surface.resolution)
    shading = shading_map(surface.normals, light_raw, cfg)
    size = surface.size
    uv, weight, shading = (_to_texels(a.astype(np.float32), size) for a in (uv, weight, shading))
    image, xy = _photo_source(photo, uv, surface.resolution, size / surface.resolution)
    h, w = image.shape[:2]
    inside = (xy[..., 0] >= -0.5) & (xy[..., 0] <= w - 0.5) & (xy[..., 1] >= -0.5) & (xy[..., 1] <= h - 0.5)
    colour = _remap(np.ascontiguousarray(image, dtype=np.float32), xy)
    albedo = np.minimum(colour / np.maximum(shading, MIN_SHADING)[..., None], 1.0)
    return PhotoSample(albedo, (weight * inside).astype(np.float32), shading)

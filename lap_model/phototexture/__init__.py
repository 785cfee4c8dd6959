"""The face's albedo texture from the photos themselves (``texture="photos"``), in the canonical frame.

The texture's UV space is the canonical frame the mesh's UVs map (texel i of T covers the canonical
R-pixel range [i R / T, (i + 1) R / T), see :mod:`lap_model.surface`).  For every photo kept:

1. **Project** each texel's point of the surface (the personalised depth, filled, destriped and
   upsampled) through the photo's predicted view into the photo, and sample the original image at its
   own resolution (``cv2.remap``; a much larger original is area-downscaled to about a texel first),
   after filtering out its sensor noise at the level estimated from the photo itself
   (:func:`.project.denoise`).
2. **De-light**: divide by the photo's predicted shading, ambient + diffuse * max(0, n . l), clamped.
3. **Weight**: visibility (z-test against the photo's z-buffer), view angle cos^p, the photo's
   confidence map 1 / sigma; the target photo counts ``TARGET_BOOST`` times.
4. **Blend** (:mod:`.blend`): align in UV and equalise colours (both over the face only), vote out
   what one photo shows and the others do not, weighted-mean low frequencies + best-facing detail
   (weights squared), complete by symmetry, then by the network's albedo (colour-matched), feather,
   push colours past the face region.

``texture="model"`` keeps the network's albedo a_t, upsampled.  :func:`render_photo` renders the
texture from any photo's predicted view (the held-out-photo check).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from ..config import ReconstructOptions, RendererConfig
from ..memo import by_content
from ..results import Light, View
from ..surface import face_oval, point_normals, relaxed_grid, surface_depth, texel_points
from . import blend
from .project import Surface, coarse_albedo, photo_geometry, sample_geometry, shift_geometry

TEXTURE_SOURCES = ("photos", "model")
DEFAULT_TEXTURE_SIZE = ReconstructOptions.texture_size
MAX_TEXTURE_SIZE = 2048
TARGET_BOOST = 2.0  # the target photo's weight factor: the asset should look most like the target (4 before
# 0.4; with the consensus vote 2 is as like the target and closer to the true albedo: docs/texture.md)
SPLAT_FACTOR = 2  # the z-buffer is splatted from surface points on a grid this many times the depth's
GEOMETRY_FACTOR = 1  # the geometry grid is at most this many times the depth's resolution (2, as in 0.2,
# is slower and about as good: benchmarks/bench_texture.py and scripts/measure_texture.py --geometry-factor)
MAX_DENOISE = 8.0  # the strongest texture_denoise accepted (the default is project.DENOISE_STRENGTH)
REGION_MARGIN = 0.06  # the photo-textured region: the face oval grown by this fraction of the frame


@dataclass(frozen=True)
class PhotoTexture:
    albedo: np.ndarray  # (T, T, 3) float32 in [0, 1]
    coverage: np.ndarray  # (T, T) float32 in [0, 1]: seen by a photo (or its mirror image)
    normal: np.ndarray  # (G, G, 3) float32 unit normals of the surface, camera space, G = min(T, 2 R)
    source: str  # "photos" or "model"
    photos: tuple[int, ...]  # indices of the photos the texture was made from


@dataclass(frozen=True)
class TextureOptions:
    """``source``: "photos" or "model"; ``size``: the texture side T; ``exclude``: photo indices left out
    of the texture (their views are still predicted: the held-out-photo check); ``denoise``: how hard
    each photo's sensor noise is filtered out (:func:`.project.denoise`; None: ``DENOISE_STRENGTH``,
    0: the photos' grain is kept)."""

    source: str = "photos"
    size: int = DEFAULT_TEXTURE_SIZE
    exclude: tuple[int, ...] = ()
    denoise: float | None = None

    @staticmethod
    def checked(source: str, size: int, exclude: Sequence[int], count: int,
                denoise: float | None = None) -> TextureOptions:  # fmt: skip
        """The options, or ConfigError naming what is wrong (``count`` photos in the collection)."""
        from ..errors import ConfigError

        if not valid_denoise(denoise):
            raise ConfigError(f"texture_denoise must be None or in [0, {MAX_DENOISE}], not {denoise!r}")
        if source not in TEXTURE_SOURCES:
            raise ConfigError(f"texture must be one of {TEXTURE_SOURCES}, not {source!r}")
        if not valid_texture_size(size):
            raise ConfigError(f"texture_size must be an integer in [16, {MAX_TEXTURE_SIZE}], not {size!r}")
        for i in exclude:
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < count:
                raise ConfigError(f"texture_exclude: {i!r} is not a photo index; the collection has {count}")
        strength = None if denoise is None else float(denoise)
        return TextureOptions(source, int(size), tuple(int(i) for i in exclude), strength)


def valid_texture_size(size) -> bool:
    """An integer texture side in [16, MAX_TEXTURE_SIZE] (the one rule the API, the CLI and the Blender
    batch check)."""
    integer = isinstance(size, (int, np.integer)) and not isinstance(size, bool)
    return integer and 16 <= size <= MAX_TEXTURE_SIZE


def valid_denoise(strength) -> bool:
    """None (the default) or a number in [0, MAX_DENOISE]; NaN is not."""
    if strength is None:
        return True
    real = isinstance(strength, (int, float, np.integer, np.floating)) and not isinstance(strength, bool)
    return real and 0.0 <= float(strength) <= MAX_DENOISE


def texture_flag_error(size, denoise) -> str | None:
    """The message for a bad ``--texture-size`` or ``--texture-denoise`` (lap-reconstruct and the Blender
    batch word their flags alike), or None when both are valid."""
    if not valid_texture_size(size):
        return f"--texture-size must be 16 to {MAX_TEXTURE_SIZE}, not {size}"
    if not valid_denoise(denoise):
        return f"--texture-denoise must be 0 to {MAX_DENOISE:g}, not {denoise}"
    return None


def texture_fields(out, prepared, target: int, cfg: RendererConfig, albedo, face, options,
                   views: Sequence[View], lights: Sequence[Light]) -> dict:  # fmt: skip
    """The texture fields of a Reconstruction from one forward pass (batch item 0), every photo seen
    from its ``views[i]`` under ``lights[i]`` (the Reconstruction's own: ``conversion.photo_views``)."""
    options = options or TextureOptions()
    depth = out.target_depth[0].detach().float().cpu().numpy()
    surface = make_surface(depth, face, options.size, cfg.fov_deg)
    if options.source == "photos":
        tex = photo_texture(out, prepared, target, albedo, face, surface, cfg, views, lights, options.exclude,
                            options.denoise)  # fmt: skip
    else:
        tex = model_texture(albedo, surface)
    return {"texture": tex.albedo, "texture_source": tex.source, "texture_coverage": tex.coverage,
            "texture_normal": tex.normal, "texture_photos": tex.photos}


def make_surface(depth: np.ndarray, face: np.ndarray | None, size: int, fov_deg: float) -> Surface:
    """The surface of the (R, R) personalised depth (filled, destriped, upsampled) for a T = ``size``
    texture: geometry on a grid of min(T, ``GEOMETRY_FACTOR`` R)."""
    resolution = depth.shape[0]
    base = surface_depth(depth, face)
    grid = min(size, GEOMETRY_FACTOR * resolution)
    points = texel_points(relaxed_grid(base, face, grid), resolution, fov_deg).astype(np.float32)
    splat = SPLAT_FACTOR * resolution
    dense = points if grid == splat else texel_points(relaxed_grid(base, face, splat), resolution, fov_deg)
    dense = dense.astype(np.float32, copy=False)
    return Surface(points, point_normals(points), dense, resolution, fov_deg, size)


@by_content  # every photo shares the face prior
def oval_region(face: np.ndarray | None, size: int, margin: float = REGION_MARGIN) -> np.ndarray:
    """(T, T) in [0, 1]: the face oval (from the face prior at R) grown by ``margin`` of the frame,
    feathered."""
    if face is None:
        return np.ones((size, size), np.float32)
    cx, cy, ax, ay = (v * size / face.shape[0] for v in face_oval(face))
    grow = margin * size
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32) + 0.5 - 0.5 * size / face.shape[0]
    r = np.sqrt(((xx - cx) / (ax + grow)) ** 2 + ((yy - cy) / (ay + grow)) ** 2)
    return np.clip((1.0 - r) * (ax + grow) / max(1.0, 0.02 * size), 0.0, 1.0).astype(np.float32)


def _network_albedo(albedo_r: np.ndarray, size: int) -> np.ndarray:
    return np.clip(upsample_rgb(albedo_r, size), 0.0, 1.0)


def upsample_rgb(image: np.ndarray, size: int) -> np.ndarray:
    interpolation = cv2.INTER_CUBIC if size > image.shape[0] else cv2.INTER_AREA
    image = np.ascontiguousarray(image, dtype=np.float32)
    return cv2.resize(image, (size, size), interpolation=interpolation)


def model_texture(albedo_r: np.ndarray, surface: Surface) -> PhotoTexture:
    size = surface.size
    return PhotoTexture(_network_albedo(albedo_r, size), np.zeros((size, size), np.float32),
                        surface.normals, "model", ())


def photo_texture(
    out, prepared: Sequence, target: int, albedo_r: np.ndarray, face: np.ndarray | None, surface: Surface,
    cfg: RendererConfig, views: Sequence[View], lights: Sequence[Light], exclude: Sequence[int] = (),
    denoise: float | None = None,
) -> PhotoTexture:
    """The texture from the photos of one forward pass ``out`` (batch item 0; its confidence maps), each
    seen from ``views[i]`` under ``lights[i]``, leaving out ``exclude``, each photo denoised at
    ``denoise`` (:func:`.project.denoise`)."""
    keep = [i for i in range(len(prepared)) if i not in set(exclude)]
    if not keep:
        return model_texture(albedo_r, surface)
    geometries = [photo_geometry(surface, prepared[i], views[i], lights[i], _sigma(out, i), cfg, denoise)
                  for i in keep]  # fmt: skip
    boosts = [TARGET_BOOST if i == target else 1.0 for i in keep]
    weights = [g.weight * b for g, b in zip(geometries, boosts, strict=True)]
    reference = keep.index(target) if target in keep else int(np.argmax([w.sum() for w in weights]))
    statistics = oval_region(face, surface.points.shape[0], margin=0.0)
    mixed, total = _mix(geometries, boosts, reference, surface.size, statistics)
    size = surface.size
    region = oval_region(face, size)
    alpha = blend.coverage(total) * region
    final, seen = blend.complete(mixed, alpha, _network_albedo(albedo_r, size), region)
    return PhotoTexture(final, seen, surface.normals, "photos", tuple(keep))


def _mix(geometries: list, boosts: list, reference: int, size: int,
         statistics: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(albedo (T, T, 3), total weight (T, T)) of the photos: aligned, equalised and blended.  The
    statistics that compare photos (alignment, colour gains, the consensus vote) are taken over the face
    only, ``statistics`` (G, G) in [0, 1]: the surface also carries each photo's own background."""
    if len(geometries) == 1:  # one photo: the blend is the identity
        sample = sample_geometry(geometries[0], size)
        return sample.albedo, sample.weight * np.float32(boosts[0])
    weights = [g.weight * b * statistics for g, b in zip(geometries, boosts, strict=True)]
    geometries, coarse = align(geometries, weights, reference)
    geometries = outvote(geometries, coarse, reference, statistics)
    weights = [g.weight * b * statistics for g, b in zip(geometries, boosts, strict=True)]
    blender = blend.Blender(size)
    gains = blend.gains(coarse, weights, reference)
    for geometry, boost, gain in zip(geometries, boosts, gains, strict=True):
        sample = sample_geometry(geometry, size, gain)
        blender.add(sample.albedo, sample.weight * np.float32(boost))
    return blender.result()


def outvote(geometries: list, coarse: list, reference: int, statistics: np.ndarray) -> list:
    """The geometries with their weights times :func:`blend.consensus` (on colours equalised with
    the unboosted weights): what one photo sees and the others do not (an occluder, a cast shadow, a
    highlight) is voted out of the texture."""
    plain = [g.weight for g in geometries]
    equalised = blend.equalise(coarse, [w * statistics for w in plain], reference)
    factors = blend.consensus(equalised, plain)
    return [dataclasses.replace(g, weight=g.weight * f) for g, f in zip(geometries, factors, strict=True)]


def align(geometries: list, weights: list, reference: int) -> tuple[list, list]:
    """Each photo shifted in UV onto the reference photo (:func:`blend.uv_shift` on the de-lit colours,
    at half the geometry grid); returns (geometries, their de-lit colours on the geometry grid)."""
    coarse = [coarse_albedo(g) for g in geometries]
    half = [cv2.resize(c, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA) for c in coarse]
    half_w = [cv2.resize(w, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA) for w in weights]
    out_g, out_c = [], []
    for i, (g, c) in enumerate(zip(geometries, coarse, strict=True)):
        dx, dy = (0.0, 0.0) if i == reference else blend.uv_shift(half[reference], half_w[reference],
                                                                   half[i], half_w[i])
        if dx or dy:
            g, c = shift_geometry(g, 2 * dx, 2 * dy), blend.translate(c, 2 * dx, 2 * dy)
        out_g.append(g)
        out_c.append(c)
    return out_g, out_c


def _sigma(out, index: int) -> np.ndarray:
    return out.conf[0, index, 0].detach().float().cpu().numpy()


def render_photo(texture: np.ndarray, normal: np.ndarray, depth: np.ndarray, face, light, view,
                 fov_deg: float, rot_center_depth: float) -> tuple[np.ndarray, np.ndarray]:
    """Render a (T, T, 3) texture on the surface of the (R, R) depth from a :class:`View` under a
    :class:`Light` (dataclasses of ``lap_model.results``), with the model's renderer, at R.

    Returns (image (R, R, 3) in [0, 1], mask (R, R) bool where the surface covers the pixel)."""
    from ..renderer import warp_canonical

    resolution = depth.shape[0]
    cosine = np.maximum(normal @ np.asarray(light.direction, dtype=np.float32), 0.0)
    shading = cv2.resize(light.ambient + light.diffuse * cosine, texture.shape[:2][::-1])
    shaded_r = upsample_rgb(texture * shading[..., None], resolution)
    base = surface_depth(depth, face)
    cfg = RendererConfig(fov_deg=fov_deg, rot_center_depth=rot_center_depth).in_view_units()
    raw = torch.tensor([[*view.rotation_deg, *view.translation]], dtype=torch.float32)
    image = torch.from_numpy(np.ascontiguousarray(shaded_r.transpose(2, 0, 1)))[None]
    with torch.no_grad():
        recon, mask, _ = warp_canonical(image, torch.tensor(base)[None], raw, cfg)  # base is read-only
    return np.clip(recon[0].permute(1, 2, 0).numpy(), 0.0, 1.0), mask[0].numpy()


__all__ = ["DEFAULT_TEXTURE_SIZE", "PhotoTexture", "TEXTURE_SOURCES", "TextureOptions", "make_surface",
           "model_texture", "photo_texture", "render_photo", "texture_fields"]

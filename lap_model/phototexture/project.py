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

from ..camera import focal_length, principal_point
from ..config import RendererConfig
from ..renderer import view_to_rt
from ..results import Light, View

ANGLE_POWER = 2.0  # view-angle weight cos^p between the texel's normal and the ray to the camera
MIN_SHADING = 0.05  # de-lighting divides by the shading clamped to at least this
VISIBILITY_TOLERANCE = 4e-3  # model units: a texel this far behind the z-buffer still counts as seen
MIN_CONFIDENCE_SIGMA = 1e-3
DENOISE_STRENGTH = 2.0  # the edge-preserving filter's colour sigma, in the photo's estimated noise (see
# denoise).  On the tuning collections 10-19 (research/tune_texture.py), 0 / 1 / 2 / 3 gave texture PSNR
# 26.54 / 26.63 / 26.70 / 26.77 dB, held-out SSIM 0.798 / 0.805 / 0.808 / 0.810: 2, as more smooths
# real detail for little gain
WINDOW_MARGIN = 4  # pixels kept around the sampled part of a photo (the filter's reach and bilinear's)


@dataclass(frozen=True)
class Surface:
    """The surface every photo is projected from, canonical camera space: points and normals (G, G, 3)
    on the geometry grid, a grid of points at least twice as fine as the crop for the z-buffer (the
    same array when the grids agree), and the texture size T.

    The surface is a bicubic upsample of the R-pixel depth, so everything geometric (where a texel
    lands in a photo, its shading, its weight) is smooth: it is computed on the geometry grid G and
    interpolated to the T texels; only the photo's colours are sampled per texel."""

    points: np.ndarray
    normals: np.ndarray
    splat_points: np.ndarray
    resolution: int  # R: the camera the views and crops are expressed at
    fov_deg: float
    size: int  # T, the texture's side


@dataclass(frozen=True)
class PhotoSample:
    albedo: np.ndarray  # (T, T, 3) float32 in [0, 1], the photo de-lit by its predicted shading
    weight: np.ndarray  # (T, T) float32 >= 0: visibility * cos^p * confidence


@dataclass(frozen=True)
class PhotoGeometry:
    """One photo's view of the surface on the geometry grid G: where each point lands in the image to
    sample, its weight and 1 / its predicted shading."""

    image: np.ndarray  # (H, W, 3) float32: the part of the original photo (or of a downscale of it, or of
    # the crop) that the surface reaches, denoised
    xy: np.ndarray  # (G, G, 2) float32 pixel coordinates in ``image``
    weight: np.ndarray  # (G, G) float32 >= 0, zero where the point falls outside the image
    inverse_shading: np.ndarray  # (G, G) float32, 1 / max(shading, MIN_SHADING)


def rotation_translation(view: View) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), T (3,)) of a :class:`View`, the Reconstruction's own (degrees and model units; its z
    carries a fit's depth shift), through the renderer's ``view_to_rt``."""
    raw = torch.tensor([[*view.rotation_deg, *view.translation]], dtype=torch.float64)
    rot, trans = view_to_rt(raw, _VIEW_UNITS)
    return rot[0].numpy(), trans[0].numpy()


_VIEW_UNITS = RendererConfig().in_view_units()  # only its ranges (all 1) are read by view_to_rt


def to_view(points: np.ndarray, rot: np.ndarray, trans: np.ndarray, rot_center: float) -> np.ndarray:
    """Canonical -> view points (..., 3), p' = R (p - o) + o + T (renderer.camera.transform_points in numpy).

    One affine ``cv2.transform`` (p' = R p + (o + T - R o)): several times faster than a numpy matmul
    on the texture's tens of thousands of points."""
    o = np.array([0.0, 0.0, rot_center])
    affine = np.concatenate([rot, (o + trans - rot @ o)[:, None]], axis=1)
    return _transform(points, affine)


def _transform(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """(..., 3) points times a (3, 3) or (3, 4) matrix (``cv2.transform``), as (..., 3) float32."""
    flat = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 1, 3)
    return cv2.transform(flat, matrix.astype(np.float32)).reshape(points.shape)


def project(points_view: np.ndarray, resolution: int, fov_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(.., 3) view points -> pixel coordinates (.., 2) in the crop at ``resolution``, and depth.

    One ``cv2.perspectiveTransform`` (u = (f x + c z) / z): several times faster than numpy's strided
    products on the z-buffer's tens of thousands of points.  A point at z = 0 gets (0, 0); every caller
    drops the points with z <= 0."""
    f, c = focal_length(resolution, fov_deg), principal_point(resolution)
    points = np.ascontiguousarray(points_view, dtype=np.float32)
    homogeneous = np.array([[f, 0, c, 0], [0, f, c, 0], [0, 0, 0, 1], [0, 0, 1, 0]], dtype=np.float64)
    projected = cv2.perspectiveTransform(points.reshape(-1, 1, 3), homogeneous).reshape(points.shape)
    return np.ascontiguousarray(projected[..., :2]), points[..., 2]


def shading_map(normals: np.ndarray, light: Light) -> np.ndarray:
    """ambient + diffuse * max(0, n . l) of the (T, T, 3) normals under one photo's predicted light."""
    # ambient + diffuse * (n . l) as one cv2.transform (a BLAS matvec spins on a busy machine)
    a, d = float(light.ambient), float(light.diffuse)
    row = np.append(d * np.asarray(light.direction, dtype=np.float64), a)[None]
    flat = np.ascontiguousarray(normals, dtype=np.float32).reshape(-1, 1, 3)
    lit = cv2.transform(flat, row.astype(np.float32))
    return np.maximum(lit.reshape(normals.shape[:-1]), np.float32(a))


def _remap(image: np.ndarray, uv: np.ndarray, border=cv2.BORDER_REPLICATE) -> np.ndarray:
    return cv2.remap(image, uv[..., 0].astype(np.float32), uv[..., 1].astype(np.float32),
                     cv2.INTER_LINEAR, borderMode=border)


def _pixels(uv: np.ndarray, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """(nearest pixel's flat index, whether it lies in the crop) of (.., 2) pixel coordinates."""
    pixel = np.rint(uv).astype(np.int32)
    x, y = pixel[..., 0], pixel[..., 1]
    inside = (x >= 0) & (x < resolution) & (y >= 0) & (y < resolution)
    return y * resolution + x, inside


def zbuffer(uv: np.ndarray, z: np.ndarray, resolution: int) -> np.ndarray:
    """(R, R) z-buffer of surface points splatted at the crop's resolution (``uv`` their pixel
    coordinates, ``z`` their depth): the nearest point falling in each pixel, ``inf`` where none falls.
    The splatted grid is twice as fine as the crop (a few points per pixel), so the nearer,
    camera-facing surface leaves no holes."""
    index, inside = _pixels(uv, resolution)
    inside &= z > 0
    buffer = torch.full((resolution * resolution,), float("inf"), dtype=torch.float32)
    values = torch.from_numpy(np.ascontiguousarray(z[inside], dtype=np.float32))
    buffer.scatter_reduce_(0, torch.from_numpy(index[inside].astype(np.int64)), values, reduce="amin")
    return buffer.numpy().reshape(resolution, resolution)


def visibility(zbuf: np.ndarray, uv: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Points not hidden behind another part of the face: z-test against the nearest depth splatted into
    the point's own pixel of ``zbuf`` (a splatted point's own splat is there, so a visible point always
    passes; nearest-neighbour lookup, so no background mixes in at silhouettes; no 3 x 3 minimum,
    which on a slope of 50 deg or more finds the surface's own neighbours nearer than the tolerance)."""
    resolution = zbuf.shape[0]
    index, inside = _pixels(uv, resolution)
    return inside & (z <= zbuf.ravel()[np.where(inside, index, 0)] + VISIBILITY_TOLERANCE)


def confidence_weight(sigma: np.ndarray, uv: np.ndarray, resolution: int) -> np.ndarray:
    """min(1, median sigma / sigma) of the photo's confidence map (its own 64 px view frame) at each texel.

    Bounded above: the confidence net learns sigma -> 0 on the background, where 1 / sigma would win."""
    size = sigma.shape[0]
    uv_small = (uv + 0.5) * (size / resolution) - 0.5
    sigma = np.maximum(sigma.astype(np.float32), MIN_CONFIDENCE_SIGMA)
    s = _remap(sigma, uv_small)
    return np.minimum(1.0, float(np.median(sigma)) / s)


def _photo_source(photo, uv: np.ndarray, resolution: int, texel_per_crop_px: float, strength=None):
    """(image, coordinates in it) to sample: the original photo at its own resolution when kept, else
    the crop, denoised (:func:`denoise` at ``strength``).  A much finer original is first
    area-downscaled to about one pixel per texel."""
    image = getattr(photo, "image", None)
    if image is None:
        return denoise(np.ascontiguousarray(photo.crop, dtype=np.float32), strength), uv
    m = np.asarray(photo.info.crop_to_original, dtype=np.float32)
    xy = uv * m[0, 0] + m[:2, 2]
    footprint = m[0, 0] / max(texel_per_crop_px, 1e-6)  # original pixels per texel
    factor = int(footprint // 1.5) if footprint >= 3.0 else 1
    if factor > 1:
        h, w = image.shape[:2]
        image = cv2.resize(image, (max(1, w // factor), max(1, h // factor)), interpolation=cv2.INTER_AREA)
        xy = (xy + 0.5) * np.float32(image.shape[1] / w) - 0.5
    image = np.ascontiguousarray(image, dtype=np.float32)
    image, xy = sampled_window(image, xy.astype(np.float32, copy=False))
    return denoise(image, strength), xy


def sampled_window(image: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the part of ``image`` the (N, N, 2) pixel coordinates ``xy`` reach, ``xy`` in it): only that part
    is denoised and sampled.  The window is clipped to the image, so a coordinate past the image's edge
    still samples the edge (``BORDER_REPLICATE``), as in the whole image."""
    h, w = image.shape[:2]
    flat = xy.reshape(-1, 2)
    low, high = finite_extent(xy)
    if not (np.isfinite(low).all() and np.isfinite(high).all()):  # (only then the slower masked search)
        reached = flat[np.isfinite(flat).all(-1)]
        if reached.size == 0:
            return image, xy
        low, high = reached.min(0), reached.max(0)
    low = np.floor(low).astype(np.int64) - WINDOW_MARGIN
    high = np.ceil(high).astype(np.int64) + WINDOW_MARGIN + 1
    x0, y0 = int(np.clip(low[0], 0, w - 1)), int(np.clip(low[1], 0, h - 1))
    x1, y1 = int(np.clip(high[0], x0 + 1, w)), int(np.clip(high[1], y0 + 1, h))
    window = np.ascontiguousarray(image[y0:y1, x0:x1])
    return window, xy - np.float32([x0, y0])


def finite_extent(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) of (N, N, 2) coordinates per axis; cv2.minMaxLoc is 20 times numpy's axis-0 reduction.
    A NaN anywhere makes both NaN, as numpy's would."""
    if not np.isfinite(xy).all():
        return np.full(2, np.nan), np.full(2, np.nan)
    bounds = [cv2.minMaxLoc(np.ascontiguousarray(xy[..., i]))[:2] for i in range(2)]
    return np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])


def noise_sigma(image: np.ndarray) -> float:
    """The standard deviation of a photo's sensor noise in each colour channel, from its (H, W, 3) float
    image in [0, 1].

    Immerkaer's estimator (1996): the 3 x 3 difference of two Laplacians cancels smooth image content and
    responds to white noise of std s with std 6 s.  The median absolute response over the three channels
    (/ 0.6745 for a Gaussian) is used instead of his mean, so that the minority of pixels on edges and
    texture do not count as noise.  The median is taken over every other row and column of the
    response (``NOISE_STRIDE``): a quarter of the samples, still tens of thousands on a face window,
    at a quarter of the full median's cost (about 2 ms a photo before, in a profile of six photos)."""
    if min(image.shape[:2]) < 3:
        return 0.0
    response = cv2.filter2D(image, -1, _IMMERKAER)[1:-1:NOISE_STRIDE, 1:-1:NOISE_STRIDE]
    return float(np.median(np.abs(response)) / (0.6745 * 6.0))


NOISE_STRIDE = 2
_IMMERKAER = np.float32([[1, -2, 1], [-2, 4, -2], [1, -2, 1]])


def denoise(image: np.ndarray, strength: float | None = None) -> np.ndarray:
    """The (H, W, 3) photo with its sensor noise filtered out before it is projected into the texture.

    A 5 x 5 bilateral filter (spatial sigma 1 px) whose colour sigma is ``strength`` (default
    ``DENOISE_STRENGTH``; 0 keeps the photo as it is) times the photo's own :func:`noise_sigma` times 3
    (OpenCV's colour distance sums the three channels' absolute differences): an edge stronger than the
    noise is kept, and a clean photo is left almost as it is.
    Why: the texture's detail comes from the photos facing each texel best, and each photo's own noise
    would otherwise be painted into the skin (docs/texture.md, 0.8)."""
    strength = DENOISE_STRENGTH if strength is None else float(strength)
    if strength <= 0.0:
        return image
    sigma = noise_sigma(image)
    if sigma <= 0.0:  # (OpenCV would take a colour sigma of 0 as 1)
        return image
    return cv2.bilateralFilter(image, 5, 3.0 * strength * sigma, 1.0)


def _to_texels(values: np.ndarray, size: int) -> np.ndarray:
    if values.shape[0] == size:
        return values
    return cv2.resize(np.ascontiguousarray(values), (size, size), interpolation=cv2.INTER_LINEAR)


def photo_weight(surface: Surface, rot, trans, cfg: RendererConfig, sigma) -> tuple[np.ndarray, np.ndarray]:
    """(crop pixel coordinates (G, G, 2), weight (G, G)) of the surface points in one photo, on the
    geometry grid: visibility * cos^p of the view angle * confidence."""
    grid = surface.points.shape[:2]
    points_view = to_view(surface.points.reshape(-1, 3), rot, trans, cfg.rot_center_depth)
    uv, z = project(points_view, surface.resolution, surface.fov_deg)
    normals_view = _transform(surface.normals.reshape(-1, 3), rot)
    facing = -np.einsum("ij,ij->i", normals_view, points_view) / np.sqrt(
        np.einsum("ij,ij->i", points_view, points_view))
    cosine = np.maximum(facing, 0.0)
    if surface.splat_points is surface.points:
        zbuf = zbuffer(uv, z, surface.resolution)
    else:
        splat = to_view(surface.splat_points.reshape(-1, 3), rot, trans, cfg.rot_center_depth)
        zbuf = zbuffer(*project(splat, surface.resolution, surface.fov_deg), surface.resolution)
    uv = uv.reshape(*grid, 2).astype(np.float32)
    seen = (visibility(zbuf, uv.reshape(-1, 2), z) & (z > 0)).reshape(grid)
    angle = cosine * cosine if ANGLE_POWER == 2.0 else cosine**ANGLE_POWER
    weight = (angle.reshape(grid) * confidence_weight(sigma, uv, surface.resolution)).astype(np.float32)
    weight *= seen
    return uv, weight


def photo_geometry(surface: Surface, photo, view: View, light: Light, sigma, cfg: RendererConfig,
                   denoise_strength: float | None = None) -> PhotoGeometry:  # fmt: skip
    """One photo (a PreparedPhoto) seen from its :class:`View` under its :class:`Light` (the
    Reconstruction's ``views[i]`` and ``lights[i]``), ``sigma`` its (S, S) confidence map."""
    rot, trans = rotation_translation(view)
    uv, weight = photo_weight(surface, rot, trans, cfg, sigma)
    shading = shading_map(surface.normals, light)
    image, xy = _photo_source(photo, uv, surface.resolution, surface.size / surface.resolution,
                              denoise_strength)  # fmt: skip
    h, w = image.shape[:2]
    inside = (xy[..., 0] >= -0.5) & (xy[..., 0] <= w - 0.5) & (xy[..., 1] >= -0.5) & (xy[..., 1] <= h - 0.5)
    return PhotoGeometry(image, xy, weight * inside, 1.0 / np.maximum(shading, MIN_SHADING))


def _delit(image: np.ndarray, xy: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """The image sampled at (N, N, 2) ``xy`` times (N, N, 3) ``factor``, at most 1."""
    colour = cv2.remap(image, xy, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    cv2.multiply(colour, factor, dst=colour)
    return np.minimum(colour, 1.0, out=colour)


def coarse_albedo(geometry: PhotoGeometry) -> np.ndarray:
    """(G, G, 3) the de-lit colours on the geometry grid (for statistics such as colour gains)."""
    inverse = geometry.inverse_shading
    return _delit(geometry.image, geometry.xy, cv2.merge([inverse, inverse, inverse]))


def sample_geometry(geometry: PhotoGeometry, size: int, gain=(1.0, 1.0, 1.0)) -> PhotoSample:
    """The (T, T) texture of one photo: the geometry interpolated to the texels in one pass, the colours
    sampled per texel, de-lit and times the per-channel ``gain``."""
    inverse = geometry.inverse_shading
    factor = cv2.merge([inverse * np.float32(g) for g in gain])
    xy, weight, factor = (_to_texels(a, size) for a in (geometry.xy, geometry.weight, factor))
    return PhotoSample(_delit(geometry.image, xy, factor), weight)


def sample_photo(surface: Surface, photo, view: View, light: Light, sigma,
                 cfg: RendererConfig) -> PhotoSample:  # fmt: skip
    """Project one photo into the texture (see the module docstring)."""
    return sample_geometry(photo_geometry(surface, photo, view, light, sigma, cfg), surface.size)


def shift_geometry(geometry: PhotoGeometry, dx: float, dy: float) -> PhotoGeometry:
    """The photo's geometry read at uv + (dx, dy) geometry-grid texels (an alignment shift)."""
    from .blend import translate

    xy = translate(geometry.xy, dx, dy)
    weight = translate(geometry.weight, dx, dy, border=cv2.BORDER_CONSTANT)
    return PhotoGeometry(geometry.image, xy, weight, translate(geometry.inverse_shading, dx, dy))

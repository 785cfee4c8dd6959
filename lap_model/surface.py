"""The face surface shared by the photo texture and the mesh: one smooth, high-resolution depth map.

The model's depth ``d_t`` (R x R) is turned into the surface both the texture and the mesh use:

1. **Fill outside the face.**  Hair and background pixels carry depth the mesh never shows; left in,
   they ring through any smooth upsampling at the rim.  Outside the (dilated) face prior they are
   replaced by a push-pull extension of the face's own depth.
2. **Destripe.**  The aggregation decoder upsamples by nearest neighbour before each 3x3 conv
   (``networks.up_block``), so the 64 px canonical depth carries a period-2 pattern, strongest across
   columns (vertical stripes on a shaded mesh).  A binomial filter matched to the 64 px grid, box(2k)
   * [1/2, 1/2] with k = R / 64, has a zero exactly at that period and removes it.
3. **Upsample** bicubically to the texture or mesh size.

Grids: a map of any size T covers the canonical frame as the R-pixel depth does, pixel areas aligned
(texel i covers UV [i / T, (i + 1) / T]), so texel i sits at canonical R-pixel u = (i + 0.5) R / T - 0.5
and the mesh's UV (u + 0.5) / R addresses it exactly.
"""

from __future__ import annotations

import cv2
import numpy as np

from .camera import focal_length, principal_point
from .memo import by_content

CANONICAL_SIZE = 64  # the grid the aggregation decoder's period-2 pattern lives on
FILL_MARGIN_PX = 3  # the face prior is dilated by this many 64 px pixels before filling outside it
OVAL_MARGIN_PX = 0.5  # the face oval reaches this far past the face prior's outermost pixel centre
FEATHER_BAND = 0.12  # the rim band (share of the oval's radius) where the relief relaxes to a smooth shell
RELAX_SIGMA = 0.08  # sigma of the smooth shell, as a share of the resolution


def push_pull_fill(values: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Fill (H, W[, C]) ``values`` where ``weight`` (H, W) is 0 by a pyramid push-pull; keeps weighted pixels.

    Every level halves the image with weighted averages; filling back up, empty pixels take the
    bilinear upsample of the coarser level.  Smooth, and the cost is a few image-sized passes.
    """
    values = np.asarray(values, dtype=np.float32)
    weight = np.clip(np.asarray(weight, dtype=np.float32), 0.0, 1.0)
    if values.ndim == 2:
        return push_pull_fill(values[..., None], weight)[..., 0]
    if min(weight.shape) <= 2 or weight.min() >= 1.0:
        if weight.max() <= 0:
            return np.zeros_like(values)
        mean = (values * weight[..., None]).sum((0, 1)) / weight.sum()
        return values * weight[..., None] + mean * (1 - weight[..., None])
    h, w = weight.shape
    half = (max(1, (w + 1) // 2), max(1, (h + 1) // 2))
    wv = cv2.resize(values * weight[..., None], half, interpolation=cv2.INTER_AREA)
    ww = cv2.resize(weight, half, interpolation=cv2.INTER_AREA)
    wv = wv.reshape(half[1], half[0], -1)
    coarse_values = np.where(ww[..., None] > 1e-6, wv / np.maximum(ww[..., None], 1e-6), 0.0)
    coarse = push_pull_fill(coarse_values, np.minimum(ww * 4.0, 1.0))
    up = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR).reshape(h, w, -1)
    return (values * weight[..., None] + up * (1 - weight[..., None])).astype(np.float32)


def destripe_kernel(resolution: int) -> np.ndarray:
    """1-D kernel box(2k) * [1/2, 1/2], k = resolution / 64: zero response at the 64 px grid's period 2."""
    k = max(1, round(resolution / CANONICAL_SIZE))
    kernel = np.convolve(np.ones(2 * k) / (2 * k), [0.5, 0.5])
    return kernel.astype(np.float64)


def destripe(depth: np.ndarray) -> np.ndarray:
    """Remove the decoder's period-2 (64 px grid) pattern from an (R, R) depth map, both axes."""
    kernel = destripe_kernel(depth.shape[0])
    out = cv2.sepFilter2D(depth.astype(np.float64), -1, kernel, kernel, borderType=cv2.BORDER_REPLICATE)
    return out.astype(np.float32)


def dilate(mask: np.ndarray, pixels: int) -> np.ndarray:
    if pixels <= 0:
        return mask.astype(bool)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * pixels + 1, 2 * pixels + 1))
    return cv2.dilate(mask.astype(np.uint8), kernel) > 0


def fill_outside(depth: np.ndarray, face: np.ndarray) -> np.ndarray:
    """(R, R) depth with the pixels outside the dilated ``face`` mask replaced by a smooth extension."""
    margin = max(1, round(FILL_MARGIN_PX * depth.shape[0] / CANONICAL_SIZE))
    keep = dilate(face, margin)
    weight = cv2.GaussianBlur(keep.astype(np.float32), (0, 0), margin / 2.0) * keep
    weight = np.clip(weight * 2.0, 0.0, 1.0)
    finite = np.isfinite(depth)
    if finite.all():  # the usual case: no stand-in needed (its median is the costly part)
        return push_pull_fill(depth.astype(np.float32), weight)
    safe = np.where(finite, depth, np.nanmedian(depth[face]) if face.any() else 1.0)
    return push_pull_fill(safe.astype(np.float32), weight)


@by_content  # the texture and the mesh of one reconstruction both ask for it
def surface_depth(depth: np.ndarray, face: np.ndarray | None) -> np.ndarray:
    """The model's (R, R) depth filled outside the face and destriped (still R x R, float32)."""
    depth = np.asarray(depth, dtype=np.float32)
    filled = depth if face is None or not face.any() else fill_outside(depth, np.asarray(face, bool))
    return destripe(filled)


def upsample(depth: np.ndarray, size: int) -> np.ndarray:
    """(R, R) -> (size, size), bicubic, pixel areas aligned (the grid rule of the module docstring)."""
    if depth.shape[0] == size:
        return depth.astype(np.float32)
    return cv2.resize(depth.astype(np.float32), (size, size), interpolation=cv2.INTER_CUBIC)


def canonical_pixels(size: int, resolution: int) -> np.ndarray:
    """Canonical R-pixel coordinate of each of ``size`` texel centres: (i + 0.5) R / size - 0.5."""
    return (np.arange(size, dtype=np.float64) + 0.5) * resolution / size - 0.5


def texel_points(depth_t: np.ndarray, resolution: int, fov_deg: float) -> np.ndarray:
    """(T, T) surface depth -> (T, T, 3) canonical camera points (results.py convention at R pixels)."""
    size = depth_t.shape[0]
    c, f = principal_point(resolution), focal_length(resolution, fov_deg)
    ray = (canonical_pixels(size, resolution) - c) / f
    z = depth_t.astype(np.float64)
    return np.stack([ray[None, :] * z, ray[:, None] * z, z], axis=-1)


def point_normals(points: np.ndarray) -> np.ndarray:
    """(H, W, 3) grid points -> unit normals facing the camera (negative z), central differences
    (one-sided at the border)."""
    du = np.empty_like(points)
    dv = np.empty_like(points)
    du[:, 1:-1] = points[:, 2:] - points[:, :-2]
    du[:, 0], du[:, -1] = points[:, 1] - points[:, 0], points[:, -1] - points[:, -2]
    dv[1:-1] = points[2:] - points[:-2]
    dv[0], dv[-1] = points[1] - points[0], points[-1] - points[-2]
    (ux, uy, uz), (vx, vy, vz) = np.moveaxis(du, -1, 0), np.moveaxis(dv, -1, 0)
    n = np.stack([vy * uz - vz * uy, vz * ux - vx * uz, vx * uy - vy * ux], axis=-1)  # v x u: at the camera
    n /= np.sqrt((n * n).sum(-1, keepdims=True)) + 1e-20
    return n.astype(np.float32)


@by_content  # every photo shares the face prior
def face_oval(face: np.ndarray) -> tuple[float, float, float, float]:
    """Axis-aligned ellipse (cx, cy, ax, ay) in pixels: the face mask's centroid and second moments
    (ax = 2 std x, ay = 2 std y), grown just enough to contain every mask pixel's centre plus half a
    pixel, so that a mesh cut along it covers the whole face region (the moment ellipse alone leaves
    the prior's jaw and temples, up to 7 % of the radius, outside)."""
    ys, xs = np.nonzero(face)
    if len(xs) < 4:
        size = face.shape[0]
        return ((size - 1) / 2, (size - 1) / 2, 0.4 * size, 0.45 * size)
    cx, cy, ax, ay = float(xs.mean()), float(ys.mean()), 2.0 * float(xs.std()), 2.0 * float(ys.std())
    grow = max(1.0, float(np.sqrt(((xs - cx) / ax) ** 2 + ((ys - cy) / ay) ** 2).max()))
    return cx, cy, ax * grow + OVAL_MARGIN_PX, ay * grow + OVAL_MARGIN_PX


@by_content
def smooth_shell(base: np.ndarray) -> np.ndarray:
    """The smooth shell the relief relaxes to in the rim band: a Gaussian of ``RELAX_SIGMA`` R."""
    sigma = RELAX_SIGMA * base.shape[0]
    return cv2.GaussianBlur(base.astype(np.float64), (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)


def rim_feather(r: np.ndarray) -> np.ndarray:
    """1 inside the face, smoothstep down to 0 on the oval (radius ``r`` = 1) over ``FEATHER_BAND``."""
    feather = np.clip((1.0 - np.minimum(r, 1.0)) / FEATHER_BAND, 0.0, 1.0)
    return feather * feather * (3 - 2 * feather)


def relaxed_grid(base: np.ndarray, face: np.ndarray | None, size: int) -> np.ndarray:
    """The (R, R) surface ``base`` upsampled to ``size`` with the rim band relaxed towards the smooth
    shell exactly as the mesh's vertices are (:func:`lap_model.mesh.face_mesh`), so a texture made on
    this surface lands on the mesh where it was sampled."""
    up = upsample(base, size)
    if face is None or not np.asarray(face).any():
        return up
    resolution = base.shape[0]
    cx, cy, ax, ay = face_oval(np.asarray(face, bool))
    lines = canonical_pixels(size, resolution)
    r = np.sqrt(((lines[None, :] - cx) / ax) ** 2 + ((lines[:, None] - cy) / ay) ** 2)
    feather = rim_feather(r)
    shell = upsample(smooth_shell(base).astype(np.float32), size)
    return (feather * up + (1 - feather) * shell).astype(np.float32)

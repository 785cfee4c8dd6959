"""A small vectorised numpy z-buffer rasteriser: the synthetic ground truth and the landmark prior's depth.

Deliberately independent of ``lap_model.renderer`` (the model's differentiable renderer): the ground
truth the model is scored against must not share its bugs; and torch-free, so that the synthetic
generator imports no torch.

Pixel convention (``lap_model.results``): pixel (u, v) is sampled at its centre, u = column, v = row.
With ``subsamples = n > 1`` each pixel is sampled on an n x n grid at offsets (k + 0.5) / n - 0.5
(k = 0..n-1) and the output has n * size rows and columns; :func:`box_downsample` averages it back.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BACKFACE_EPS = 1e-9  # screen area below which a triangle is treated as degenerate


@dataclass
class Fragments:
    """What the z-buffer kept at each sample."""

    triangle: np.ndarray  # (H, W) int64, index of the visible triangle, -1 where nothing is drawn
    bary: np.ndarray  # (H, W, 3) float64, barycentric weights of the visible point (perspective-correct)
    depth: np.ndarray  # (H, W) float64, depth of the visible point, +inf where nothing is drawn

    @property
    def covered(self) -> np.ndarray:
        return self.triangle >= 0


def to_sample_grid(points_px: np.ndarray, subsamples: int) -> np.ndarray:
    """Pixel-centre coordinates at the output size -> integer coordinates of the n x n sample grid."""
    return (points_px + 0.5) * subsamples - 0.5


def rasterize(
    points_px: np.ndarray,
    depth: np.ndarray,
    triangles: np.ndarray,
    size: int,
    subsamples: int = 1,
    perspective: bool = True,
    cull: int = 1,
) -> Fragments:
    """Z-buffer the triangles.

    points_px: (V, 2) pixel coordinates (u, v) at the output ``size``; depth: (V,) positive depths
    (nearer = smaller); triangles: (T, 3) vertex indices.  ``perspective`` interpolates 1/depth linearly
    in screen space (exact for a pinhole camera); False interpolates depth itself (orthographic).
    ``cull``: +1 keeps triangles whose screen winding is counter-clockwise in (u, v) with v down,
    i.e. ``cross(p1 - p0, p2 - p0) > 0``; -1 keeps the other winding; 0 keeps both.
    """
    grid = size * subsamples
    pts = to_sample_grid(np.asarray(points_px, np.float64), subsamples)
    tri = np.asarray(triangles, np.int64)
    p0, p1, p2 = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    area = (p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1]) - (p1[:, 1] - p0[:, 1]) * (p2[:, 0] - p0[:, 0])
    keep = np.abs(area) > BACKFACE_EPS
    if cull:
        keep &= np.sign(area) == cull
    zs = np.asarray(depth, np.float64)[tri]
    keep &= (zs[:, 0] > 0) & (zs[:, 1] > 0) & (zs[:, 2] > 0)
    candidates = _candidate_samples(p0, p1, p2, keep, grid)
    if candidates is None:
        return _empty(grid)
    face, px, py = candidates
    coeffs = _edge_coefficients(p0, p1, p2, area)[face]  # (K, 3, 3)
    weights = coeffs[:, :, 0] * px[:, None] + coeffs[:, :, 1] * py[:, None] + coeffs[:, :, 2]
    inside = (weights[:, 0] >= -1e-9) & (weights[:, 1] >= -1e-9) & (weights[:, 2] >= -1e-9)
    face, px, py, weights = face[inside], px[inside], py[inside], weights[inside]
    z_tri = zs[face]
    if perspective:
        scaled = weights / z_tri
        z = 1.0 / (scaled[:, 0] + scaled[:, 1] + scaled[:, 2])
        weights = scaled * z[:, None]
    else:
        z = weights[:, 0] * z_tri[:, 0] + weights[:, 1] * z_tri[:, 1] + weights[:, 2] * z_tri[:, 2]
    return _resolve_nearest(face, px, py, weights, z, grid)


def _empty(grid: int) -> Fragments:
    return Fragments(
        np.full((grid, grid), -1, np.int64), np.zeros((grid, grid, 3)), np.full((grid, grid), np.inf)
    )


def _candidate_samples(p0, p1, p2, keep, grid):
    """Every (triangle, sample) pair inside each kept triangle's bounding box, as flat arrays."""
    lo = np.minimum(np.minimum(p0, p1), p2)
    hi = np.maximum(np.maximum(p0, p1), p2)
    x0 = np.clip(np.ceil(lo[:, 0]), 0, grid).astype(np.int64)
    y0 = np.clip(np.ceil(lo[:, 1]), 0, grid).astype(np.int64)
    x1 = np.clip(np.floor(hi[:, 0]), -1, grid - 1).astype(np.int64)
    y1 = np.clip(np.floor(hi[:, 1]), -1, grid - 1).astype(np.int64)
    width = np.where(keep, np.maximum(x1 - x0 + 1, 0), 0)
    height = np.where(keep, np.maximum(y1 - y0 + 1, 0), 0)
    count = width * height
    total = int(count.sum())
    if total == 0:
        return None
    face = np.repeat(np.arange(len(count)), count)
    start = np.cumsum(count) - count
    local = np.arange(total) - start[face]
    w = width[face]
    px = x0[face] + local % w
    py = y0[face] + local // w
    return face, px, py


def _edge_coefficients(a, b, c, area) -> np.ndarray:
    """(T, 3, 3) coefficients c: barycentric weight i of (x, y) is c[:, i, 0] x + c[:, i, 1] y + c[:, i, 2].

    Weight of a vertex = signed area of the sub-triangle opposite it over the triangle's area.
    """
    area = np.where(area == 0, 1.0, area)
    out = np.empty((len(a), 3, 3))
    for i, (p, q) in enumerate(((b, c), (c, a), (a, b))):
        out[:, i, 0] = (p[:, 1] - q[:, 1]) / area
        out[:, i, 1] = (q[:, 0] - p[:, 0]) / area
        out[:, i, 2] = (p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]) / area
    return out


def _resolve_nearest(face, px, py, weights, z, grid) -> Fragments:
    """Keep the nearest fragment per sample; an exact depth tie goes to the higher triangle index."""
    sample = py * grid + px
    nearest = np.full(grid * grid, np.inf)
    np.minimum.at(nearest, sample, z)
    win = z == nearest[sample]
    sample, face, weights, z = sample[win], face[win], weights[win], z[win]
    owner = np.full(grid * grid, -1, np.int64)
    np.maximum.at(owner, sample, face)
    keep = face == owner[sample]
    sample, weights, z = sample[keep], weights[keep], z[keep]
    out = _empty(grid)
    out.triangle.reshape(-1)[:] = owner
    out.bary.reshape(-1, 3)[sample] = weights
    out.depth.reshape(-1)[sample] = z
    return out


def interpolate(fragments: Fragments, triangles: np.ndarray, attributes: np.ndarray, fill=0.0) -> np.ndarray:
    """Per-sample attribute (H, W, C) from per-vertex ``attributes`` (V, C); ``fill`` where uncovered."""
    covered = fragments.covered
    out = np.full(fragments.triangle.shape + attributes.shape[1:], fill, dtype=np.float64)
    corners = np.asarray(triangles)[fragments.triangle[covered]]  # (K, 3)
    values = attributes[corners]  # (K, 3, C)
    out[covered] = np.einsum("kj,kj...->k...", fragments.bary[covered], values)
    return out


def box_downsample(image: np.ndarray, factor: int) -> np.ndarray:
    """Average ``factor`` x ``factor`` blocks of an (H, W, ...) array."""
    if factor == 1:
        return image
    h, w = image.shape[:2]
    shaped = image.reshape(h // factor, factor, w // factor, factor, *image.shape[2:])
    return shaped.mean(axis=(1, 3))

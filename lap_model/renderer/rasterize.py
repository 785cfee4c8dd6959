"""A z-buffer rasteriser for depth-map meshes, in plain PyTorch (replaces Unsup3D's neural_renderer).

The mesh is the H x W grid of vertices, two triangles per cell with Unsup3D's diagonal (from vertex
(i + 1, j) to (i, j + 1)); both orientations are drawn (neural_renderer's ``fill_back=True``).

How it works, all without Python loops over triangles or pixels:

1. Project the vertices into the output camera.
2. (no grad) Enumerate each triangle's candidate pixel centres *row by row*: the rows between its top and
   bottom vertex, and on each row the columns between the row's two edge crossings.  The work is
   proportional to the pixels a triangle really covers; a bounding box would explode on the long thin
   triangles of a rough depth map.  Spans are widened by ``EDGE_MARGIN_PX`` so that pixel centres lying
   exactly on an edge or vertex (every pixel, for the identity view) are never lost to rounding.
3. (no grad) Depth of every candidate by perspective-correct barycentric interpolation, then the winner per
   pixel by one ``scatter_reduce(amin)`` over an int64 key (float32 depth bits << 32 | triangle index).  A
   positive float's bit pattern orders like the float, so the key picks the nearest triangle and breaks
   exact ties (pixels on shared edges and vertices) towards the lowest triangle index, deterministically.
4. (with grad) Recompute the winners' depth from their vertices, so that the depth is differentiable with
   respect to the vertex positions and the autograd graph holds one triangle per pixel, not per candidate.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..config import RendererConfig
from .camera import project

EDGE_MARGIN_PX = 1e-3  # spans are widened by this much, in pixels, so that on-edge pixel centres count
NEAR_DEPTH = 0.1  # triangles with a vertex nearer than this are dropped (neural_renderer's near plane)
MIN_AREA_PX2 = 1e-10  # triangles seen edge-on (zero projected area) cannot be hit by a ray
_NO_HIT = torch.iinfo(torch.int64).max


def background_depth(cfg: RendererConfig) -> float:
    """The depth given to pixels no triangle covers: Unsup3D's clamp ceiling, max_depth + (max - min) / 2."""
    return cfg.max_depth + (cfg.max_depth - cfg.min_depth) / 2


DEFAULT_BACKGROUND = background_depth(RendererConfig())


def grid_faces(height: int, width: int, device=None) -> Tensor:
    """Vertex indices (into the flattened H x W grid) of the mesh triangles, shape [2 (H-1)(W-1), 3].

    First all cells' upper-left triangles ((i, j), (i+1, j), (i, j+1)), then all lower-right ones
    ((i, j+1), (i+1, j), (i+1, j+1)), as in Unsup3D's ``get_face_idx``.
    """
    idx = torch.arange(height * width, device=device).view(height, width)
    upper = torch.stack([idx[:-1, :-1], idx[1:, :-1], idx[:-1, 1:]], dim=-1).reshape(-1, 3)
    lower = torch.stack([idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]], dim=-1).reshape(-1, 3)
    return torch.cat([upper, lower], dim=0)


def _cross2(a: Tensor, b: Tensor) -> Tensor:
    """z of the 2D cross product, [..., 2] x [..., 2] -> [...]."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def barycentric_depth(tri_uv: Tensor, tri_z: Tensor, pixel: Tensor) -> Tensor:
    """Depth of a triangle at pixel centres, by perspective-correct interpolation (exact for a plane).

    tri_uv: [N, 3, 2] projected vertices; tri_z: [N, 3] their depths; pixel: [N, 2] (u, v).  Returns [N].
    Screen-space barycentric weights are clamped to >= 0 and renormalised: pixels within the edge margin
    but outside the triangle then get the depth of its nearest edge point instead of an extrapolation,
    which could be far off for a sliver triangle.
    """
    a, b, c = tri_uv.unbind(1)
    area = _cross2(b - a, c - a)
    weights = torch.stack(
        [_cross2(b - pixel, c - pixel), _cross2(c - pixel, a - pixel), _cross2(a - pixel, b - pixel)], dim=-1
    ) / area.unsqueeze(-1)
    weights = weights.clamp(min=0)
    weights = weights / weights.sum(-1, keepdim=True)
    return 1.0 / (weights / tri_z).sum(-1)


def _repeat_by_count(counts: Tensor) -> tuple[Tensor, Tensor]:
    """For counts [N], the owner index of each of the sum(counts) items and the item's rank within it."""
    owner = torch.repeat_interleave(torch.arange(counts.numel(), device=counts.device), counts)
    first = torch.cumsum(counts, 0) - counts
    rank = torch.arange(owner.numel(), device=counts.device) - first[owner]
    return owner, rank


def _lerp_at(y: Tensor, y0: Tensor, y1: Tensor, x0: Tensor, x1: Tensor) -> Tensor:
    """x on the segment (x0, y0)-(x1, y1) at height y, clamped to the segment (safe for horizontal ones)."""
    t = ((y - y0) / (y1 - y0).clamp(min=1e-30)).clamp(0.0, 1.0)
    return x0 + (x1 - x0) * t


def _pixel_index_range(low: Tensor, high: Tensor, size: int) -> tuple[Tensor, Tensor]:
    """First integer >= low and the count of integers up to high, inside [0, size - 1]."""
    first = torch.ceil(low.clamp(-1.0, float(size))).long().clamp(min=0)
    last = torch.floor(high.clamp(-1.0, float(size))).long().clamp(max=size - 1)
    return first, (last - first + 1).clamp(min=0)


def _candidate_pixels(tri_uv: Tensor, size: int) -> tuple[Tensor, Tensor, Tensor]:
    """Row-by-row enumeration of the pixel centres each triangle may cover.

    tri_uv: [N, 3, 2] projected triangles (invalid ones already removed).  Returns (triangle [M] indices into
    N, column [M], row [M]) for the M candidates.
    """
    v_sorted, order = tri_uv[..., 1].sort(dim=1)
    u_sorted = tri_uv[..., 0].gather(1, order)
    v_top, v_mid, v_bot = v_sorted.unbind(1)
    u_top, u_mid, u_bot = u_sorted.unbind(1)

    first_row, row_count = _pixel_index_range(v_top - EDGE_MARGIN_PX, v_bot + EDGE_MARGIN_PX, size)
    span_tri, row_rank = _repeat_by_count(row_count)
    row = first_row[span_tri] + row_rank

    # The row's crossings: one on the long edge top-bottom, one on top-mid (above mid) or mid-bottom.
    # Rows inside the margin but beyond a vertex are evaluated at that vertex.
    vt, vm, vb = v_top[span_tri], v_mid[span_tri], v_bot[span_tri]
    ut, um, ub = u_top[span_tri], u_mid[span_tri], u_bot[span_tri]
    y = torch.minimum(torch.maximum(row.to(tri_uv.dtype), vt), vb)
    x_long = _lerp_at(y, vt, vb, ut, ub)
    x_short = torch.where(y < vm, _lerp_at(y, vt, vm, ut, um), _lerp_at(y, vm, vb, um, ub))
    left = torch.minimum(x_long, x_short) - EDGE_MARGIN_PX
    right = torch.maximum(x_long, x_short) + EDGE_MARGIN_PX

    first_col, col_count = _pixel_index_range(left, right, size)
    cand_span, col_rank = _repeat_by_count(col_count)
    return span_tri[cand_span], first_col[cand_span] + col_rank, row[cand_span]


def _drawable_triangles(tri_uv: Tensor, tri_z: Tensor) -> Tensor:
    """Mask [N] of triangles that can be hit: in front of the near plane, finite, not seen edge-on."""
    a, b, c = tri_uv.unbind(1)
    area = _cross2(b - a, c - a)
    finite = torch.isfinite(tri_uv).all(dim=(1, 2)) & torch.isfinite(tri_z).all(dim=1)
    return finite & (tri_z.min(dim=1).values > NEAR_DEPTH) & (area.abs() > MIN_AREA_PX2)


def _zbuffer_winners(tri_uv: Tensor, tri_z: Tensor, tri_batch: Tensor, size: int, batch: int) -> Tensor:
    """Index of the nearest triangle at each output pixel, or -1 where none covers it.

    tri_uv: [N, 3, 2], tri_z: [N, 3], tri_batch: [N] image of each triangle.  Returns [batch * size * size].
    """
    tri, col, row = _candidate_pixels(tri_uv, size)
    pixel_uv = torch.stack([col, row], dim=-1).to(tri_uv.dtype)
    depth = barycentric_depth(tri_uv[tri], tri_z[tri], pixel_uv)
    pixel = (tri_batch[tri] * size + row) * size + col
    # Depth is > NEAR_DEPTH > 0 here, so its float32 bits order like the depth itself.
    key = (depth.float().view(torch.int32).long() << 32) | tri
    zbuffer = torch.full((batch * size * size,), _NO_HIT, dtype=torch.int64, device=tri_uv.device)
    zbuffer.scatter_reduce_(0, pixel, key, reduce="amin")
    return torch.where(zbuffer == _NO_HIT, -1, zbuffer & 0xFFFFFFFF)


def rasterize_depth(
    points_view: Tensor, fov_deg: float, out_size: int, background: float = DEFAULT_BACKGROUND
) -> tuple[Tensor, Tensor]:
    """Z-buffer depth of the grid mesh of ``points_view`` seen by the pinhole camera at ``out_size``.

    points_view: [B, H, W, 3] camera-space vertices (the canonical depth's points after the view transform).
    Returns (depth [B, So, So], mask [B, So, So] bool) with So = out_size.  Covered pixels get the depth of
    the nearest triangle, differentiable w.r.t. its three vertices; uncovered ones get ``background`` (default
    1.2 = max_depth + (max_depth - min_depth) / 2, the value Unsup3D's clamp gives them) and mask False.
    """
    batch, height, width, _ = points_view.shape
    uv, z = project(points_view, fov_deg, out_size)
    faces = grid_faces(height, width, points_view.device)  # [F, 3]
    # Global vertex indices of every triangle of every image: [B * F, 3].
    image_offsets = torch.arange(batch, device=faces.device).view(-1, 1, 1) * (height * width)
    vertex_ids = (faces.unsqueeze(0) + image_offsets).reshape(-1, 3)
    uv_flat, z_flat = uv.reshape(-1, 2), z.reshape(-1)

    with torch.no_grad():
        tri_uv, tri_z = uv_flat[vertex_ids], z_flat[vertex_ids]
        drawable = torch.nonzero(_drawable_triangles(tri_uv, tri_z)).squeeze(1)
        tri_batch = drawable // faces.shape[0]
        winner_local = _zbuffer_winners(tri_uv[drawable], tri_z[drawable], tri_batch, out_size, batch)
        hit = winner_local >= 0
        hit_pixels = torch.nonzero(hit).squeeze(1)
        winners = drawable[winner_local[hit_pixels]]

    win_ids = vertex_ids[winners]  # [P, 3]
    pixel_uv = torch.stack([hit_pixels % out_size, (hit_pixels // out_size) % out_size], dim=-1)
    hit_depth = barycentric_depth(uv_flat[win_ids], z_flat[win_ids], pixel_uv.to(points_view.dtype))
    depth = torch.full((batch * out_size * out_size,), background, dtype=points_view.dtype, device=z.device)
    depth = depth.index_put((hit_pixels,), hit_depth)
    return depth.view(batch, out_size, out_size), hit.view(batch, out_size, out_size)

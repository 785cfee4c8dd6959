"""A z-buffer rasteriser for depth-map meshes, in plain PyTorch (replaces Unsup3D's neural_renderer).

The mesh is the H x W grid of vertices, two triangles per cell with Unsup3D's diagonal (from vertex
(i + 1, j) to (i, j + 1)); both orientations are drawn (neural_renderer's ``fill_back=True``).

How it works, all without Python loops over triangles or pixels:

1. Project the vertices into the output camera; sort each triangle's vertices from top to bottom and cut it
   at the middle vertex into an upper and a lower trapezoid, each bounded left and right by one edge
   (:mod:`.trapezoids`).
2. (no grad) Enumerate each trapezoid's candidate pixel centres *row by row*: on each of its rows, the
   columns between the two edges.  The work is proportional to the rows and pixels a triangle really
   covers; a bounding box would explode on the long thin triangles of a rough depth map.  Spans are widened
   by ``EDGE_MARGIN_PX`` so that pixel centres lying exactly on an edge or vertex (every pixel, for the
   identity view) are never lost to rounding.
3. (no grad) Inverse depth 1/z of every candidate, interpolated linearly in screen space along the two
   edges and then along the span.  1/z is affine in screen space on a plane, so this is perspective-correct,
   and being a convex combination it never leaves the triangle's depth range, even at margin pixels of
   sliver triangles.  The winner per pixel comes from one ``scatter_reduce(amax)`` over an int64 key
   (float32 bits of 1/z << 32 | (2^31 - 1 - trapezoid index)): a positive float's bit pattern orders like
   the float, so the key picks the nearest surface and breaks exact ties (pixels on shared edges and
   vertices) towards the lowest index, deterministically.  Trapezoids are drawn in chunks of a bounded
   number of rows (a Python loop over chunks, not triangles) to bound memory and stay in cache.
4. (with grad) Recompute the winners' depth from their vertices with the same formulas, so that the depth
   is differentiable w.r.t. the vertex positions and the autograd graph holds one triangle per pixel, not
   one per candidate.

On a CPU, per-element work dominates, so the data is kept as contiguous columns (one tensor per vertex
corner and quantity) and tiny reductions such as ``argmin`` over 3 elements are written out as
elementwise comparisons: both are several times faster than their compact forms here.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from ..config import RendererConfig
from .camera import project
from .trapezoids import (
    Corners,
    Trapezoids,
    cut_trapezoids,
    gather_corners,
    inverse_depth_at,
    safe_reciprocal,
    sorted_corner_ids,
)

EDGE_MARGIN_PX = 1e-3  # spans are widened by this much, in pixels, so that on-edge pixel centres count
NEAR_DEPTH = 0.1  # triangles with a vertex nearer than this are dropped (neural_renderer's near plane)
MIN_AREA_PX2 = 1e-10  # triangles seen edge-on (zero projected area) cannot be hit by a ray
_TIE_BASE = 2**31 - 1  # the z-buffer key's low word holds (this - trapezoid index)
# Rows drawn at once (~100 bytes each).  On a CPU a chunk that stays in cache is several times faster on
# rough depth than one big pass; on an accelerator bigger chunks mean fewer kernel launches.
SPANS_PER_CHUNK_CPU = 1 << 17
SPANS_PER_CHUNK_ACCELERATOR = 1 << 22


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


def _drawable(u: Corners, v: Corners, valid_vertex: Tensor, ids: Corners) -> Tensor:
    """Mask [N] of triangles that can be hit: all corners valid (finite, in front of the near plane) and
    not seen edge-on (zero projected area).  valid_vertex: [V] bool."""
    area = (u.mid - u.top) * (v.bottom - v.top) - (v.mid - v.top) * (u.bottom - u.top)
    corners_valid = gather_corners(valid_vertex, ids)
    return corners_valid.top & corners_valid.mid & corners_valid.bottom & (area.abs() > MIN_AREA_PX2)


def _ceil_index(x: Tensor, size: int) -> Tensor:
    """ceil(x) as an integer, computed on x clamped to [-1, size] so that huge values cannot overflow."""
    return torch.ceil(x.clamp(-1.0, float(size))).long()


def _floor_index(x: Tensor, size: int) -> Tensor:
    return torch.floor(x.clamp(-1.0, float(size))).long()


def _trapezoid_rows(v: Corners, drawable: Tensor, size: int) -> tuple[Tensor, Tensor]:
    """First row and row count [2N] of the triangles' upper and lower trapezoids, inside the image.

    Every row within the margin of the triangle goes to exactly one part: to the upper one when it lies
    above the middle vertex, else to the lower one.  Triangles that are not drawable get no rows.
    """
    first = _ceil_index(v.top - EDGE_MARGIN_PX, size).clamp(min=0)
    last = _floor_index(v.bottom + EDGE_MARGIN_PX, size).clamp(max=size - 1)
    # Rows r < v.mid are upper ones; with a flat top (mid == top) all rows, margin rows included, are lower.
    split = torch.where(v.mid > v.top, _ceil_index(v.mid, size), first)
    split = torch.minimum(torch.maximum(split, first), last + 1)
    starts = torch.cat([first, split])
    counts = torch.cat([split - first, last - split + 1]).clamp(min=0)
    return starts, counts * drawable.repeat(2)


def _expand_counts(counts: Tensor) -> tuple[Tensor, Tensor]:
    """For counts [N], the owner (index into N) of each of the sum(counts) items and its rank within it."""
    owner = torch.repeat_interleave(torch.arange(counts.numel(), device=counts.device), counts)
    first = torch.cumsum(counts, 0) - counts
    return owner, torch.arange(owner.numel(), device=counts.device) - first.index_select(0, owner)


def chunk_bounds(counts: Tensor, budget: int) -> list[tuple[int, int]]:
    """Consecutive ranges [lo, hi) of trapezoids holding about ``budget`` spans each (at most ``budget`` plus
    one trapezoid's rows).  counts: [2N] rows per trapezoid."""
    if counts.numel() == 0:
        return []
    ends = torch.cumsum(counts, 0)
    total = int(ends[-1])
    if total <= budget:
        return [(0, counts.numel())]
    marks = torch.arange(budget, total, budget, device=counts.device, dtype=ends.dtype)
    cuts = (torch.searchsorted(ends, marks) + 1).tolist()
    bounds = sorted({0, counts.numel(), *cuts})
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def _draw_trapezoids(
    traps: Trapezoids, lo: int, starts: Tensor, counts: Tensor, trap_batch: Tensor, size: int, zbuffer: Tensor
) -> None:
    """Z-buffer the trapezoids lo, lo + 1, ... into ``zbuffer`` [B * size * size] (in place, amax of keys).

    starts, counts: the first row and row count of these trapezoids; traps, trap_batch: of all of them.
    This is the hot loop on rough depth (millions of spans and candidates), so the per-candidate step uses
    precomputed per-span values; it computes :func:`inverse_depth_at` up to rounding.
    """
    dtype = traps.y0.dtype
    owner, row_rank = _expand_counts(counts)
    trap, row = owner + lo, starts.index_select(0, owner) + row_rank

    # Spans: where both edges cross each row.  Count their columns first: on rough depth most rows of a long
    # sliver hold no pixel centre, and only the spans that do are carried on.
    y0, inv_height, xa, dxa, xb, dxb = (c.index_select(0, trap) for c in traps[:6])
    s = ((row.to(dtype) - y0) * inv_height).clamp(0.0, 1.0)  # row_fraction
    xa, xb = xa + dxa * s, xb + dxb * s
    first_col = _ceil_index(torch.minimum(xa, xb) - EDGE_MARGIN_PX, size).clamp(min=0)
    last_col = _floor_index(torch.maximum(xa, xb) + EDGE_MARGIN_PX, size).clamp(max=size - 1)
    col_count = (last_col - first_col + 1).clamp(min=0)
    filled = torch.nonzero(col_count).squeeze(1)
    trap, row, s, xa, xb, first_col, col_count = (
        t.index_select(0, filled) for t in (trap, row, s, xa, xb, first_col, col_count)
    )

    # Per filled span: 1/z at both crossings, the offset and scale of the fraction along the row, and the
    # flat index of its first pixel.
    wa = traps.wa.index_select(0, trap) + traps.dwa.index_select(0, trap) * s
    wb = traps.wb.index_select(0, trap) + traps.dwb.index_select(0, trap) * s
    span_values = (first_col.to(dtype) - xa, safe_reciprocal(xb - xa), wa, wb - wa)
    pixel0 = (trap_batch.index_select(0, trap) * size + row) * size + first_col

    # Candidates: one per (span, column).
    span, col_rank = _expand_counts(col_count)
    offset, inv_width, w_start, w_step = (c.index_select(0, span) for c in span_values)
    inverse_depth = w_start + w_step * ((offset + col_rank.to(dtype)) * inv_width).clamp(0.0, 1.0)
    pixel, c_trap = pixel0.index_select(0, span) + col_rank, trap.index_select(0, span)

    # 1/z > 0 here, so its float32 bits order like the value: amax picks the nearest surface, and the low
    # word (MAX - index) breaks exact ties towards the lowest index.
    key = (inverse_depth.float().view(torch.int32).long() << 32) | (_TIE_BASE - c_trap)
    zbuffer.scatter_reduce_(0, pixel, key, reduce="amax")


def _zbuffer_winners(
    traps: Trapezoids, starts: Tensor, counts: Tensor, trap_batch: Tensor, size: int, batch: int
) -> Tensor:
    """Index of the trapezoid nearest to the camera at each output pixel, or -1 where none covers it.

    traps: 2N trapezoids; starts, counts: [2N] their rows (:func:`_trapezoid_rows`); trap_batch: [2N] the
    image of each.  Returns [batch * size * size].  The trapezoids are drawn in chunks of a bounded
    number of rows, which also bounds the memory on rough depth; amax keys combine across chunks exactly
    as within one.
    """
    zbuffer = torch.zeros(batch * size * size, dtype=torch.int64, device=counts.device)
    budget = SPANS_PER_CHUNK_CPU if counts.is_cpu else SPANS_PER_CHUNK_ACCELERATOR
    for lo, hi in chunk_bounds(counts, budget):
        _draw_trapezoids(traps, lo, starts[lo:hi], counts[lo:hi], trap_batch, size, zbuffer)
    return torch.where(zbuffer == 0, -1, _TIE_BASE - (zbuffer & 0xFFFFFFFF))


class Winners(NamedTuple):
    """The z-buffer's answer for each output pixel: which triangle is nearest (:func:`zbuffer_winners`)."""

    pixels: Tensor  # [P] flat indices (into B x So x So) of the covered pixels
    corners: Corners  # [P] each the winning triangle's vertex ids, top to bottom
    upper: Tensor  # [P] bool: the winner is the triangle's upper trapezoid
    hit: Tensor  # [B, So, So] bool


def zbuffer_winners(points_view: Tensor, fov_deg: float, out_size: int) -> Winners:
    """The nearest triangle at each pixel of the grid mesh of ``points_view`` [B, H, W, 3] (no grad).

    A test-time fit can keep these for a few steps while its vertices move a little, and interpolate the
    depth anew each step (:func:`depth_at_winners`): the z-buffer is most of a render's cost."""
    batch, height, width, _ = points_view.shape
    if out_size < 2 or height < 2 or width < 2:
        raise ValueError(f"need at least 2 x 2 vertices and pixels, got {height} x {width} -> {out_size}")
    with torch.no_grad():
        uv, z = project(points_view, fov_deg, out_size)
        u_all, v_all, w_all = uv[..., 0].reshape(-1), uv[..., 1].reshape(-1), 1.0 / z.reshape(-1)
        vertex_ids = _mesh_vertex_ids(batch, height, width, points_view.device)
        ids = sorted_corner_ids(v_all, vertex_ids)
        u, v, w = (gather_corners(x, ids) for x in (u_all, v_all, w_all))
        valid_vertex = (
            torch.isfinite(u_all) & torch.isfinite(v_all) & (w_all > 0) & (w_all < 1.0 / NEAR_DEPTH)
        )
        starts, counts = _trapezoid_rows(v, _drawable(u, v, valid_vertex, ids), out_size)
        n_tri = vertex_ids.shape[0]
        trap_batch = (torch.arange(2 * n_tri, device=points_view.device) % n_tri) // (n_tri // batch)
        winner = _zbuffer_winners(cut_trapezoids(u, v, w), starts, counts, trap_batch, out_size, batch)
        hit = winner >= 0
        hit_pixels = torch.nonzero(hit).squeeze(1)
        win_trap = winner.index_select(0, hit_pixels)
        win_ids = ids.take(win_trap % n_tri)
    return Winners(hit_pixels, win_ids, win_trap < n_tri, hit.view(batch, out_size, out_size))


def _mesh_vertex_ids(batch: int, height: int, width: int, device) -> Tensor:
    """[B * F, 3] global vertex indices of every triangle of every image."""
    faces = grid_faces(height, width, device)
    image_offsets = torch.arange(batch, device=device).view(-1, 1, 1) * (height * width)
    return (faces.unsqueeze(0) + image_offsets).reshape(-1, 3)


def depth_at_winners(points_view: Tensor, fov_deg: float, winners: Winners,
                     background: float = DEFAULT_BACKGROUND) -> Tensor:  # fmt: skip
    """[B, So, So] the depth of each covered pixel on its winning triangle (differentiable w.r.t. the
    vertices ``points_view`` [B, H, W, 3]), ``background`` elsewhere; So is the winners' side."""
    batch, out_size = winners.hit.shape[0], winners.hit.shape[-1]
    uv, z = project(points_view, fov_deg, out_size)
    u_all, v_all, w_all = uv[..., 0].reshape(-1), uv[..., 1].reshape(-1), 1.0 / z.reshape(-1)  # [V], autograd
    # The z-buffer's formulas again, now with autograd, for one trapezoid per covered pixel.
    traps = cut_trapezoids(*(gather_corners(x, winners.corners) for x in (u_all, v_all, w_all)))  # 2P
    hit_pixels = winners.pixels
    n_hit = hit_pixels.shape[0]
    traps = traps.take(torch.arange(n_hit, device=hit_pixels.device) + n_hit * (~winners.upper).long())
    dtype = points_view.dtype
    col, row = (hit_pixels % out_size).to(dtype), ((hit_pixels // out_size) % out_size).to(dtype)
    hit_depth = 1.0 / inverse_depth_at(traps, row, col)
    depth = torch.full((batch * out_size * out_size,), background, dtype=dtype, device=points_view.device)
    return depth.index_put((hit_pixels,), hit_depth).view(batch, out_size, out_size)


def rasterize_depth(
    points_view: Tensor, fov_deg: float, out_size: int, background: float = DEFAULT_BACKGROUND
) -> tuple[Tensor, Tensor]:
    """Z-buffer depth of the grid mesh of ``points_view`` seen by the pinhole camera at ``out_size``.

    points_view: [B, H, W, 3] camera-space vertices (the canonical depth's points after the view transform).
    Returns (depth [B, So, So], mask [B, So, So] bool) with So = out_size.  Covered pixels get the depth of
    the nearest triangle, differentiable w.r.t. its three vertices; uncovered ones get ``background`` (default
    1.2 = max_depth + (max_depth - min_depth) / 2, the value Unsup3D's clamp gives them) and mask False.
    """
    winners = zbuffer_winners(points_view, fov_deg, out_size)
    return depth_at_winners(points_view, fov_deg, winners, background), winners.hit

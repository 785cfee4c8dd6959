"""Drawing the z-buffer of a depth-grid mesh (steps 1-4 of :mod:`.rasterize`): triangles in screen
space cut into trapezoids, their rows of candidate pixels, and the nearest per pixel.

A triangle's corners are sorted from top to bottom (:func:`sorted_corner_ids`) and the triangle is cut at
its middle vertex into an upper and a lower trapezoid, each bounded left and right by one edge
(:func:`cut_trapezoids`); 1/z at a pixel centre is interpolated along the two edges, then along the span
(:func:`inverse_depth_at`), which is perspective-correct since 1/z is affine in screen space on a plane.
:func:`nearest_triangles` draws every trapezoid (no grad); the winners' depth is evaluated again, with
autograd, from their barycentric coordinates (:func:`~.rasterize.depth_at_winners`).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

TINY = 1e-12  # pixels; a flat trapezoid or a one-point span, where a fraction along it is taken as 0


class Corners(NamedTuple):
    """One quantity at the three corners of N triangles, from top to bottom (by v); each [N]."""

    top: Tensor
    mid: Tensor
    bottom: Tensor

    def take(self, index: Tensor) -> Corners:
        return Corners(*(c.index_select(0, index) for c in self))


def sorted_corner_ids(v: Tensor, vertex_ids: Tensor) -> Corners:
    """Each triangle's vertex indices ordered from top to bottom (stably, by v).

    v: [V] vertex rows; vertex_ids: [N, 3].  A three-element bubble sort of compare-and-swaps.
    """
    ids = [vertex_ids[:, k].contiguous() for k in range(3)]
    rows = [v.index_select(0, i) for i in ids]
    for i, j in ((0, 1), (1, 2), (0, 1)):
        swap = rows[i] > rows[j]
        rows[i], rows[j] = torch.where(swap, rows[j], rows[i]), torch.where(swap, rows[i], rows[j])
        ids[i], ids[j] = torch.where(swap, ids[j], ids[i]), torch.where(swap, ids[i], ids[j])
    return Corners(*ids)


def gather_corners(values: Tensor, ids: Corners) -> Corners:
    """values [V] at the corners ids (each [N]) -> Corners of [N]."""
    return Corners(*(values.index_select(0, i) for i in ids))


def safe_reciprocal(x: Tensor) -> Tensor:
    """1 / x, and 0 where |x| <= TINY, so that a fraction along a flat or one-point range is 0.

    The masked denominator keeps the backward pass finite: a clamped near-zero denominator would give
    0 * inf = NaN gradients in float32 even where the result is unused.
    """
    wide = x.abs() > TINY
    return torch.where(wide, 1.0 / torch.where(wide, x, torch.ones_like(x)), torch.zeros_like(x))


class Trapezoids(NamedTuple):
    """Trapezoids as columns, each [2N]: the upper parts of N triangles (cut at their middle vertex), then
    the lower parts, so trapezoid k belongs to triangle k % N.

    Each has a first row ``y0`` and ``inv_height`` (0 if flat), and is bounded by edge A (the long edge
    top-bottom) and edge B (the short one), given as x (``xa``, ``xb``) and 1/z (``wa``, ``wb``) at the first
    row and their change down to the last row (``dxa``, ``dxb``, ``dwa``, ``dwb``).
    """

    y0: Tensor
    inv_height: Tensor
    xa: Tensor
    dxa: Tensor
    xb: Tensor
    dxb: Tensor
    wa: Tensor
    dwa: Tensor
    wb: Tensor
    dwb: Tensor

    def take(self, index: Tensor) -> Trapezoids:
        return Trapezoids(*(c.index_select(0, index) for c in self))


def cut_trapezoids(u: Corners, v: Corners, w: Corners) -> Trapezoids:
    """Cut N triangles (u, v pixel coordinates and w = 1/z at their sorted corners) into 2N trapezoids."""
    t_cut = ((v.mid - v.top) * safe_reciprocal(v.bottom - v.top)).clamp(0.0, 1.0)
    u_cut = u.top + (u.bottom - u.top) * t_cut  # the long edge at the middle vertex's row
    w_cut = w.top + (w.bottom - w.top) * t_cut
    upper = (
        v.top,
        v.mid - v.top,
        u.top,
        u_cut - u.top,
        u.top,
        u.mid - u.top,
        w.top,
        w_cut - w.top,
        w.top,
        w.mid - w.top,
    )
    lower = (
        v.mid,
        v.bottom - v.mid,
        u_cut,
        u.bottom - u_cut,
        u.mid,
        u.bottom - u.mid,
        w_cut,
        w.bottom - w_cut,
        w.mid,
        w.bottom - w.mid,
    )
    y0, height, *rest = (torch.cat(pair) for pair in zip(upper, lower, strict=True))
    return Trapezoids(y0, safe_reciprocal(height), *rest)


def row_fraction(traps: Trapezoids, row: Tensor) -> Tensor:
    """How far down its trapezoid each row is, in [0, 1]; rows beyond it (inside the margin) are clamped.

    traps: columns of [N]; row: [N] (float).  Returns [N].
    """
    return ((row - traps.y0) * traps.inv_height).clamp(0.0, 1.0)


def inverse_depth_at(traps: Trapezoids, row: Tensor, col: Tensor) -> Tensor:
    """1/z of the trapezoids' planes at pixel centres, clamped into each row's span.

    traps: columns of [N]; row, col: [N] (float).  Returns [N].
    """
    s = row_fraction(traps, row)
    xa, xb = traps.xa + traps.dxa * s, traps.xb + traps.dxb * s
    wa, wb = traps.wa + traps.dwa * s, traps.wb + traps.dwb * s
    # Interpolate from edge A towards edge B; the fraction is clamped so margin pixels get an end value.
    return wa + (wb - wa) * ((col - xa) * safe_reciprocal(xb - xa)).clamp(0.0, 1.0)


EDGE_MARGIN_PX = 1e-3  # spans are widened by this much, in pixels, so that on-edge pixel centres count
NEAR_DEPTH = 0.1  # triangles with a vertex nearer than this are dropped (neural_renderer's near plane)
MIN_AREA_PX2 = 1e-10  # triangles seen edge-on (zero projected area) cannot be hit by a ray
_TIE_BASE = 2**31 - 1  # the z-buffer key's low word holds (this - trapezoid index)
# Rows drawn at once (~100 bytes each).  On a CPU a chunk that stays in cache is several times faster on
# rough depth than one big pass; on an accelerator bigger chunks mean fewer kernel launches.
SPANS_PER_CHUNK_CPU = 1 << 17
SPANS_PER_CHUNK_ACCELERATOR = 1 << 22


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


def nearest_triangles(u_all: Tensor, v_all: Tensor, w_all: Tensor, vertex_ids: Tensor, out_size: int,
                      batch: int) -> tuple[Tensor, Corners, Tensor]:  # fmt: skip
    """The nearest triangle at each output pixel (no grad).  u_all, v_all [V] the vertices' pixel
    coordinates, w_all [V] their 1/z; vertex_ids [B * F, 3].  Returns (covered pixels [P] flat into
    B x So x So, the winners' corner ids [P] top to bottom, hit [B * So * So] bool)."""
    with torch.no_grad():
        ids = sorted_corner_ids(v_all, vertex_ids)
        u, v, w = (gather_corners(x, ids) for x in (u_all, v_all, w_all))
        valid_vertex = (
            torch.isfinite(u_all) & torch.isfinite(v_all) & (w_all > 0) & (w_all < 1.0 / NEAR_DEPTH)
        )
        starts, counts = _trapezoid_rows(v, _drawable(u, v, valid_vertex, ids), out_size)
        n_tri = vertex_ids.shape[0]
        trap_batch = (torch.arange(2 * n_tri, device=u_all.device) % n_tri) // (n_tri // batch)
        winner = _zbuffer_winners(cut_trapezoids(u, v, w), starts, counts, trap_batch, out_size, batch)
        hit = winner >= 0
        hit_pixels = torch.nonzero(hit).squeeze(1)
        win_trap = winner.index_select(0, hit_pixels)
        return hit_pixels, ids.take(win_trap % n_tri), hit


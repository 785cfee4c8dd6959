"""Triangles in screen space cut into trapezoids, the rasteriser's geometry (:mod:`.rasterize`).

A triangle's corners are sorted from top to bottom (:func:`sorted_corner_ids`) and the triangle is cut at
its middle vertex into an upper and a lower trapezoid, each bounded left and right by one edge
(:func:`cut_trapezoids`); 1/z at a pixel centre is interpolated along the two edges, then along the span
(:func:`inverse_depth_at`), which is perspective-correct since 1/z is affine in screen space on a plane.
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

"""A z-buffer rasteriser for depth-map meshes, in plain PyTorch (replaces Unsup3D's neural_renderer).

The mesh is the H x W grid of vertices, two triangles per cell with Unsup3D's diagonal (from vertex
(i + 1, j) to (i, j + 1)); both orientations are drawn (neural_renderer's ``fill_back=True``).

How it works, all without Python loops over triangles or pixels:

1. Project the vertices into the output camera; sort each triangle's vertices from top to bottom and cut it
   at the middle vertex into an upper and a lower trapezoid, each bounded left and right by one edge
   (steps 1-4 are drawn in :mod:`.zbuffer`).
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
4. (with grad) Recompute the winners' depth from their vertices, so that the depth is differentiable
   w.r.t. the vertex positions and the autograd graph holds one triangle per pixel, not one per
   candidate: 1/z is the screen-space barycentric mix of the corners' 1/z (:func:`barycentrics`), the
   same affine function that step 3 evaluates along edges and spans.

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
from .zbuffer import Corners, gather_corners, nearest_triangles, safe_reciprocal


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


class Winners(NamedTuple):
    """The z-buffer's answer for each output pixel: which triangle is nearest (:func:`zbuffer_winners`)."""

    pixels: Tensor  # [P] flat indices (into B x So x So) of the covered pixels
    corners: Corners  # [P] each the winning triangle's vertex ids (into B x H x W), top to bottom
    columns: Tensor  # [P] each covered pixel centre's column
    rows: Tensor  # [P] and row
    grid_columns: Corners  # [P] each corner's column on the vertex grid
    grid_rows: Corners  # [P] and row
    hit: Tensor  # [B, So, So] bool


def zbuffer_winners(points_view: Tensor, fov_deg: float, out_size: int) -> Winners:
    """The nearest triangle at each pixel of the grid mesh of ``points_view`` [B, H, W, 3] (no grad).

    A test-time fit can keep these for a few steps while its vertices move a little, and interpolate the
    depth anew each step (:func:`depth_at_winners`): the z-buffer is most of a render's cost."""
    batch, height, width, _ = points_view.shape
    if out_size < 2 or height < 2 or width < 2:
        raise ValueError(f"need at least 2 x 2 vertices and pixels, got {height} x {width} -> {out_size}")
    with torch.no_grad():
        u_all, v_all, w_all = screen_values(points_view, fov_deg, out_size)
        vertex_ids = _mesh_vertex_ids(batch, height, width, points_view.device)
        pixels, corners, hit = nearest_triangles(u_all, v_all, w_all, vertex_ids, out_size, batch)
        dtype = points_view.dtype
        columns, rows = (pixels % out_size).to(dtype), ((pixels // out_size) % out_size).to(dtype)
        grid_columns = Corners(*((ids % width).to(dtype) for ids in corners))
        grid_rows = Corners(*(((ids // width) % height).to(dtype) for ids in corners))
    hit = hit.view(batch, out_size, out_size)
    return Winners(pixels, corners, columns, rows, grid_columns, grid_rows, hit)


def _mesh_vertex_ids(batch: int, height: int, width: int, device) -> Tensor:
    """[B * F, 3] global vertex indices of every triangle of every image."""
    faces = grid_faces(height, width, device)
    image_offsets = torch.arange(batch, device=device).view(-1, 1, 1) * (height * width)
    return (faces.unsqueeze(0) + image_offsets).reshape(-1, 3)


def screen_values(points_view: Tensor, fov_deg: float, out_size: int) -> tuple[Tensor, Tensor, Tensor]:
    """Each vertex's u, v in pixels of the ``out_size`` image and its 1/z, each [B * H * W]."""
    uv, z = project(points_view, fov_deg, out_size)
    return uv[..., 0].reshape(-1), uv[..., 1].reshape(-1), 1.0 / z.reshape(-1)


BARYCENTRIC_SLACK = 0.01  # how far outside [0, 1] a weight may be before it is clamped


def barycentrics(u: Corners, v: Corners, winners: Winners) -> Corners:
    """Screen-space barycentric weights [P] (summing to 1) of the covered pixel centres in their winning
    triangles, whose corners sit at (``u``, ``v``) (Corners of [P]) in pixels.

    A pixel centre inside the z-buffer's edge margin, just outside its triangle, keeps its slightly
    negative weights (the triangle's plane, extended by a thousandth of a pixel); only on a sliver
    triangle, where that margin is far in its own terms, are they clamped to ``BARYCENTRIC_SLACK``
    outside [0, 1] and renormalised, so the point stays near the triangle.  A degenerate triangle gives
    all the weight to its top corner, as the z-buffer's zero-height trapezoid does."""
    e1u, e1v, e2u, e2v = u.mid - u.top, v.mid - v.top, u.bottom - u.top, v.bottom - v.top
    pu, pv = winners.columns - u.top, winners.rows - v.top
    inverse_area = safe_reciprocal(e1u * e2v - e1v * e2u)
    low, high = -BARYCENTRIC_SLACK, 1.0 + BARYCENTRIC_SLACK
    mid = ((pu * e2v - pv * e2u) * inverse_area).clamp(low, high)
    bottom = ((e1u * pv - e1v * pu) * inverse_area).clamp(low, high)
    top = (1.0 - mid - bottom).clamp(min=low)
    total = top + mid + bottom  # 1, or more where a weight was clamped
    return Corners(top / total, mid / total, bottom / total)


def mix(weights: Corners, values: Corners) -> Tensor:
    """[P] the ``weights``' combination of ``values`` (both Corners of [P])."""
    return weights.top * values.top + weights.mid * values.mid + weights.bottom * values.bottom


def scatter_pixels(values: Tensor, winners: Winners, fill: float) -> Tensor:
    """[B, So, So]: ``values`` [P] at the covered pixels, ``fill`` elsewhere."""
    batch, out_size = winners.hit.shape[0], winners.hit.shape[-1]
    full = values.new_full((batch * out_size * out_size,), fill)
    return full.index_put((winners.pixels,), values).view(batch, out_size, out_size)


def winner_weights(points_view: Tensor, fov_deg: float, winners: Winners) -> tuple[Corners, Corners]:
    """(each covered pixel's :func:`barycentrics` in its winning triangle, the triangle's corners' 1/z),
    both Corners of [P], differentiable w.r.t. the vertices ``points_view`` [B, H, W, 3]."""
    screen = screen_values(points_view, fov_deg, winners.hit.shape[-1])
    u, v, inverse_depth = (gather_corners(x, winners.corners) for x in screen)
    return barycentrics(u, v, winners), inverse_depth


def depth_at_winners(points_view: Tensor, fov_deg: float, winners: Winners,
                     background: float = DEFAULT_BACKGROUND) -> Tensor:  # fmt: skip
    """[B, So, So] the depth of each covered pixel on its winning triangle (differentiable w.r.t. the
    vertices ``points_view`` [B, H, W, 3]), ``background`` elsewhere; So is the winners' side."""
    weights, inverse_depth = winner_weights(points_view, fov_deg, winners)
    return scatter_pixels(1.0 / mix(weights, inverse_depth), winners, background)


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

"""Unsup3D's reprojection Pi: a canonical (frontal) image and depth seen from another viewpoint."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from ..config import RendererConfig
from .camera import (
    depth_to_points,
    inverse_transform_points,
    pixels_to_grid_sample_coords,
    project,
    transform_points,
    view_to_rt,
)
from .rasterize import (
    Winners,
    background_depth,
    mix,
    rasterize_depth,
    scatter_pixels,
    winner_weights,
    zbuffer_winners,
)
from .zbuffer import Corners, gather_corners

INSIDE_TOLERANCE_PX = 1e-2  # canonical grid border pixels land on its edge up to rounding; keep them


def view_winners(canon_depth: Tensor, view: Tensor, cfg: RendererConfig,
                 out_size: int | None = None) -> Winners:  # fmt: skip
    """The z-buffer winners of :func:`warp_canonical`'s render (no grad), to reuse for a few steps."""
    out_size = canon_depth.shape[-1] if out_size is None else out_size
    with torch.no_grad():
        return zbuffer_winners(points_in_view(canon_depth, view, cfg), cfg.fov_deg, out_size)


def points_in_view(canon_depth: Tensor, view: Tensor, cfg: RendererConfig) -> Tensor:
    """[B, H, W, 3]: the points of the canonical depth [B, H, W] moved into the views [B, 6]."""
    R, T = view_to_rt(view, cfg)
    return transform_points(depth_to_points(canon_depth, cfg.fov_deg), R, T, cfg.rot_center_depth)


def clamp_view_depth(depth: Tensor, cfg: RendererConfig) -> Tensor:
    """Unsup3D keeps the warped depth within [min - margin, max + margin], margin = (max - min) / 2."""
    margin = (cfg.max_depth - cfg.min_depth) / 2
    return depth.clamp(cfg.min_depth - margin, cfg.max_depth + margin)


def canonical_sampling_grid(view_depth: Tensor, R: Tensor, T: Tensor, cfg: RendererConfig, canon_size: int):
    """Where each photo pixel comes from in the canonical image.

    view_depth: [B, So, So].  Returns (uv [B, So, So, 2] canonical pixel coordinates, z [B, So, So]).
    """
    points_view = depth_to_points(view_depth, cfg.fov_deg)
    points_canon = inverse_transform_points(points_view, R, T, cfg.rot_center_depth)
    return project(points_canon, cfg.fov_deg, canon_size)


def warp_canonical(
    canon_image: Tensor, canon_depth: Tensor, view: Tensor, cfg: RendererConfig, out_size: int | None = None,
    winners: Winners | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """Render the canonical image from the viewpoint ``view`` (Unsup3D's Pi, eq. 1 of the paper).

    canon_image: [B, C, H, W]; canon_depth: [B, H, W] (H == W); view: [B, 6] raw tanh viewpoint.
    out_size: side So of the output (default H); the camera keeps the same field of view.
    Returns (recon [B, C, So, So], mask [B, So, So] bool, view_depth [B, So, So]).

    The canonical mesh is transformed by the view and rasterised; each photo pixel lies on its winning
    triangle, whose corners are canonical pixels, so it comes from the canonical image at the
    perspective-correct mix of those pixels (:func:`canonical_uv`), where the image is sampled
    (bilinear, align_corners=True): Unsup3D's back-projection with the rendered depth and the inverse
    view, in closed form.  ``mask`` is True where the mesh covers the pixel; ``recon`` is 0 elsewhere.
    ``view_depth`` is clamped like Unsup3D's and is 1.2 (``background_depth``) where nothing is hit.
    ``winners``: the z-buffer of an earlier, nearby surface and view (:func:`view_winners`), kept by a
    test-time fit between its steps; the depth is still interpolated anew (default: drawn here).
    """
    batch, _, height, width = canon_image.shape
    if canon_depth.shape != (batch, height, width):
        raise ValueError(
            f"canonical depth {tuple(canon_depth.shape)} does not match image {tuple(canon_image.shape)}"
        )
    out_size = height if out_size is None else out_size
    points_view = points_in_view(canon_depth, view, cfg)
    if winners is None:
        winners = zbuffer_winners(points_view, cfg.fov_deg, out_size)
    weights, w = winner_weights(points_view, cfg.fov_deg, winners)
    view_depth = clamp_view_depth(scatter_pixels(1.0 / mix(weights, w), winners, background_depth(cfg)), cfg)
    uv = canonical_uv(weights, w, gather_corners(canon_depth.reshape(-1), winners.corners), winners)
    # Clamping keeps margin samples at the canonical border from blending with grid_sample's zero padding.
    coords = pixels_to_grid_sample_coords(uv, height).clamp(-1.0, 1.0)
    grid = torch.stack([scatter_pixels(c, winners, 0.0) for c in coords], -1)
    recon = F.grid_sample(canon_image, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    return recon * winners.hit.unsqueeze(1).to(recon.dtype), winners.hit, view_depth


def canonical_uv(weights: Corners, inverse_depth: Corners, canon_depth: Corners, winners: Winners) -> Tensor:
    """[2, P] (u, v) where each covered photo pixel comes from in the canonical image, in its pixels.

    ``weights`` are the pixel's screen barycentrics in the view; ``inverse_depth`` its triangle's
    corners' 1/z in the view and ``canon_depth`` their canonical depth d (Corners of [P]).  The pixel's
    point mixes the corners' 3D points with the perspective-correct weights weight * (1/z); the view's
    rigid motion keeps that mix, and projecting it into the canonical camera, where corner k is the
    point d_k * ray(g_k) of its grid pixel g_k, gives
    sum_k weight_k (d_k / z_k) g_k / sum_k weight_k (d_k / z_k)."""
    mixes = Corners(*(a * b * c for a, b, c in zip(weights, inverse_depth, canon_depth, strict=True)))
    total = mixes.top + mixes.mid + mixes.bottom
    return torch.stack([mix(mixes, winners.grid_columns), mix(mixes, winners.grid_rows)]) / total


def sample_canonical(
    canon_image: Tensor, view_depth: Tensor, hit: Tensor, R: Tensor, T: Tensor, cfg: RendererConfig
) -> tuple[Tensor, Tensor]:
    """The second half of :func:`warp_canonical`: a canonical image [B, C, H, W] sampled at the photo
    pixels of an already rasterised ``view_depth`` [B, So, So] (clamped) with its coverage ``hit``.

    Another canonical map seen through the same depth and view (the face region, after the render)
    needs no second z-buffer.  Returns (image [B, C, So, So], mask [B, So, So] bool)."""
    height = canon_image.shape[-2]
    uv, _ = canonical_sampling_grid(view_depth, R, T, cfg, height)
    lo, hi = -INSIDE_TOLERANCE_PX, height - 1 + INSIDE_TOLERANCE_PX
    inside = ((uv >= lo) & (uv <= hi)).all(dim=-1)
    mask = hit & inside
    # Clamping keeps in-tolerance border samples from blending with grid_sample's zero padding.
    grid = pixels_to_grid_sample_coords(uv, height).clamp(-1.0, 1.0)
    recon = F.grid_sample(canon_image, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    return recon * mask.unsqueeze(1).to(recon.dtype), mask


VISIBILITY_TOLERANCE = 4e-3  # model depth units: a point this far behind the photo's z-buffer is hidden


def unwrap_photo(
    photo: Tensor, canon_depth: Tensor, view: Tensor, cfg: RendererConfig
) -> tuple[Tensor, Tensor]:
    """The photo seen in the canonical frame: the inverse of :func:`warp_canonical` (texture unwrapping).

    photo: [B, C, P, P] (any size P: the camera keeps the field of view); canon_depth: [B, S, S];
    view: [B, 6] raw tanh viewpoint.  Returns (image [B, C, S, S], visible [B, S, S] float in {0, 1}).

    Each canonical pixel's point is moved by the view and projected into the photo, where the photo is
    sampled (bilinear).  ``visible`` is 1 where the point lands inside the photo and is not behind the
    surface's own z-buffer there (by more than ``VISIBILITY_TOLERANCE``): the side of the nose turned
    away, or the cheek behind it, gets 0 and its colour is zeroed.
    """
    size = photo.shape[-1]
    points_view = points_in_view(canon_depth, view, cfg)
    grid, visible = _visible_grid(points_view, cfg, size)
    visible = visible.to(photo.dtype)
    image = F.grid_sample(photo, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    return image * visible[:, None], visible


def unwrap_visibility(canon_depth: Tensor, view: Tensor, cfg: RendererConfig, size: int) -> Tensor:
    """[B, S, S] bool: where :func:`unwrap_photo` sees each canonical pixel in a photo of side ``size``."""
    return _visible_grid(points_in_view(canon_depth, view, cfg), cfg, size)[1]


def _visible_grid(points_view: Tensor, cfg: RendererConfig, size: int) -> tuple[Tensor, Tensor]:
    """(grid_sample coordinates [B, S, S, 2] of the points in the photo, visible [B, S, S] bool)."""
    zbuffer, _ = rasterize_depth(points_view, cfg.fov_deg, size, background=background_depth(cfg))
    uv, z = project(points_view, cfg.fov_deg, size)
    grid = pixels_to_grid_sample_coords(uv, size)
    seen_depth = F.grid_sample(zbuffer[:, None], grid, mode="bilinear", padding_mode="border",
                               align_corners=True)[:, 0]  # fmt: skip
    inside = (grid.abs() <= 1.0).all(dim=-1)
    return grid, inside & (z <= seen_depth + VISIBILITY_TOLERANCE)

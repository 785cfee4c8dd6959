"""Pinhole camera and rigid viewpoint transforms in torch: the differentiable twin of :mod:`lap_model.camera`.

The focal length and the principal point are the numpy camera's own (re-exported here); the rotation
and the transforms are written again in torch, batched and differentiable, and tests/model/test_camera.py
checks that the two agree.

Camera space: +Z looks forward (away from the camera), +X is image right, +Y is image down.  A square image of
``size`` pixels has focal length f = (size - 1) / (2 tan(fov / 2)) and centre c = (size - 1) / 2, so pixel
(u, v) at depth z is the point ((u - c) z / f, (v - c) z / f, z).  Pixel coordinates are those of pixel
centres: u = 0 is the centre of the first column, which is what ``grid_sample(align_corners=True)`` uses.

Every function is batched, differentiable and follows its inputs' device and dtype.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..camera import focal_length, principal_point
from ..config import RendererConfig


def intrinsics(size: int, fov_deg: float, dtype: torch.dtype | None = None, device=None) -> Tensor:
    """The 3x3 matrix K mapping camera points to homogeneous pixels, ``[[f, 0, c], [0, f, c], [0, 0, 1]]``."""
    f, c = focal_length(size, fov_deg), principal_point(size)
    return torch.tensor([[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]], dtype=dtype, device=device)


def pixel_grid(height: int, width: int, dtype: torch.dtype, device) -> Tensor:
    """Pixel-centre coordinates (u, v) of an image, shape [H, W, 2]; u indexes columns, v rows."""
    v = torch.arange(height, dtype=dtype, device=device)
    u = torch.arange(width, dtype=dtype, device=device)
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    return torch.stack([uu, vv], dim=-1)


def depth_to_points(depth: Tensor, fov_deg: float) -> Tensor:
    """Camera-space points of every pixel centre of a square depth map.

    depth: [B, H, W] with H == W (depth along the camera axis).  Returns [B, H, W, 3].
    """
    _, height, width = depth.shape
    if height != width:
        raise ValueError(f"depth maps must be square, got {height}x{width}")
    f, c = focal_length(width, fov_deg), principal_point(width)
    uv = pixel_grid(height, width, depth.dtype, depth.device)
    rays_xy = (uv - c) / f  # [H, W, 2], the ray through each pixel at unit depth
    xy = rays_xy.unsqueeze(0) * depth.unsqueeze(-1)
    return torch.cat([xy, depth.unsqueeze(-1)], dim=-1)


def project(points: Tensor, fov_deg: float, size: int) -> tuple[Tensor, Tensor]:
    """Pinhole projection into a ``size`` x ``size`` image.

    points: [B, ..., 3] camera-space points with z > 0.  Returns (uv [B, ..., 2] in pixels, z [B, ...]).
    """
    f, c = focal_length(size, fov_deg), principal_point(size)
    z = points[..., 2]
    uv = points[..., :2] / z.unsqueeze(-1) * f + c
    return uv, z


def pixels_to_grid_sample_coords(uv: Tensor, size: int) -> Tensor:
    """Pixel-centre coordinates [..., 2] to ``grid_sample`` coordinates in [-1, 1] (align_corners=True)."""
    return uv / (size - 1) * 2.0 - 1.0


def euler_to_rotation(angles_rad: Tensor) -> Tensor:
    """Rotation matrices R = Rz @ Ry @ Rx (Unsup3D's ``get_rotation_matrix``): x first, then y, then z.

    angles_rad: [B, 3] = (pitch about x, yaw about y, roll about z) in radians.  Returns [B, 3, 3].
    """
    cos, sin = angles_rad.cos(), angles_rad.sin()
    one, zero = torch.ones_like(cos[:, 0]), torch.zeros_like(cos[:, 0])
    cx, cy, cz = cos.unbind(1)
    sx, sy, sz = sin.unbind(1)
    rx = torch.stack([one, zero, zero, zero, cx, -sx, zero, sx, cx], dim=1).view(-1, 3, 3)
    ry = torch.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], dim=1).view(-1, 3, 3)
    rz = torch.stack([cz, -sz, zero, sz, cz, zero, zero, zero, one], dim=1).view(-1, 3, 3)
    return rz @ ry @ rx


def view_to_rt(view: Tensor, cfg: RendererConfig) -> tuple[Tensor, Tensor]:
    """Rotation and translation from the raw (tanh) output of the viewpoint network.

    view: [B, 6] in [-1, 1]; view[:, :3] * ``xyz_rotation_range_deg`` are the Euler angles in degrees (pitch,
    yaw, roll), view[:, 3:5] * ``xy_translation_range`` and view[:, 5] * ``z_translation_range`` the
    translation.  Returns (R [B, 3, 3], T [B, 3]).
    """
    angles = view[:, :3] * math.radians(cfg.xyz_rotation_range_deg)
    translation = torch.cat(
        [view[:, 3:5] * cfg.xy_translation_range, view[:, 5:6] * cfg.z_translation_range], dim=1
    )
    return euler_to_rotation(angles), translation


def _rotation_centre(rot_center_depth: float, like: Tensor) -> Tensor:
    return torch.tensor([0.0, 0.0, rot_center_depth], dtype=like.dtype, device=like.device)


def _flatten_points(points: Tensor) -> tuple[Tensor, torch.Size]:
    return points.reshape(points.shape[0], -1, 3), points.shape


def transform_points(points: Tensor, R: Tensor, T: Tensor, rot_center_depth: float) -> Tensor:
    """Canonical -> view: rotate about (0, 0, rot_center_depth), then translate.  p' = R (p - o) + o + T.

    points: [B, ..., 3]; R: [B, 3, 3]; T: [B, 3].  Returns [B, ..., 3].
    """
    flat, shape = _flatten_points(points)
    centre = _rotation_centre(rot_center_depth, points)
    moved = (flat - centre) @ R.transpose(1, 2) + centre + T.unsqueeze(1)
    return moved.reshape(shape)


def inverse_transform_points(points: Tensor, R: Tensor, T: Tensor, rot_center_depth: float) -> Tensor:
    """View -> canonical, the inverse of :func:`transform_points`: p = R^T (p' - T - o) + o.

    points: [B, ..., 3]; R: [B, 3, 3]; T: [B, 3].  Returns [B, ..., 3].
    """
    flat, shape = _flatten_points(points)
    centre = _rotation_centre(rot_center_depth, points)
    # Row vectors times R equal R^T applied to column vectors.
    moved = (flat - T.unsqueeze(1) - centre) @ R + centre
    return moved.reshape(shape)


def rescale_depth(normalised: torch.Tensor, cfg: RendererConfig) -> torch.Tensor:
    """[-1, 1] -> [min_depth, max_depth]: the networks' depth range (the model and the prior share it)."""
    return (1 + normalised) / 2 * cfg.max_depth + (1 - normalised) / 2 * cfg.min_depth


def normalise_depth(depth: torch.Tensor, cfg: RendererConfig) -> torch.Tensor:
    """[min_depth, max_depth] -> [-1, 1]; the inverse of :func:`rescale_depth`."""
    return (2 * depth - cfg.max_depth - cfg.min_depth) / (cfg.max_depth - cfg.min_depth)

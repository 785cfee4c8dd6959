"""Differentiable renderer of LAP/Unsup3D in plain PyTorch (CPU and GPU alike, any float dtype).

Camera convention: see :mod:`lap_model.results` (+Z forward, x right, y down).  Light directions point from
the surface towards the light and normals towards the camera; see :mod:`lap_model.renderer.shading`.
"""

from .camera import (
    depth_to_points,
    euler_to_rotation,
    intrinsics,
    inverse_transform_points,
    project,
    transform_points,
    view_to_rt,
)
from .rasterize import background_depth, grid_faces, rasterize_depth
from .renderer import Renderer, RenderResult
from .shading import depth_to_normals, light_from_raw, shade
from .warp import unwrap_photo, warp_canonical

__all__ = [
    "Renderer",
    "RenderResult",
    "background_depth",
    "depth_to_normals",
    "depth_to_points",
    "euler_to_rotation",
    "grid_faces",
    "intrinsics",
    "inverse_transform_points",
    "light_from_raw",
    "project",
    "rasterize_depth",
    "shade",
    "transform_points",
    "view_to_rt",
    "unwrap_photo",
    "warp_canonical",
]

"""The renderer of Unsup3D/LAP as one object: canonical shading, then the reprojection to a view."""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor

from ..config import RendererConfig
from .shading import depth_to_normals, light_from_raw, shade
from .warp import warp_canonical


@dataclass(frozen=True)
class RenderResult:
    """What :meth:`Renderer.render` produces.  B = batch, H = canonical size, So = output size."""

    image: Tensor  # [B, 3, So, So] the shaded canonical image seen from the view; 0 outside ``mask``
    mask: Tensor  # [B, So, So] bool, covered by the mesh
    view_depth: Tensor  # [B, So, So] depth in the view (clamped; background 1.2)
    shading: Tensor  # [B, 1, H, W] canonical Lambertian shading
    normals: Tensor  # [B, H, W, 3] canonical unit normals, towards the camera
    canonical_image: Tensor  # [B, 3, H, W] the shaded canonical image before the warp


class Renderer:
    """Stateless renderer: holds only its :class:`RendererConfig`, no parameters and nothing per call."""

    def __init__(self, cfg: RendererConfig | None = None):
        self.cfg = cfg if cfg is not None else RendererConfig()

    def normals(self, depth: Tensor) -> Tensor:
        """depth [B, H, W] -> unit normals [B, H, W, 3] facing the camera."""
        return depth_to_normals(depth, self.cfg.fov_deg)

    def shade(self, albedo: Tensor, depth: Tensor, light_raw: Tensor) -> tuple[Tensor, Tensor]:
        """albedo [B, 3, H, W] in [-1, 1], depth [B, H, W], light_raw [B, 4] (tanh) ->
        (image [B, 3, H, W], shading [B, 1, H, W])."""
        ambient, diffuse, direction = light_from_raw(light_raw, self.cfg)
        return shade(albedo, self.normals(depth), ambient, diffuse, direction)

    def warp(
        self, image: Tensor, depth: Tensor, view: Tensor, out_size: int | None = None
    ) -> tuple[Tensor, Tensor, Tensor]:
        """image [B, C, H, W], depth [B, H, W], view [B, 6] (tanh) ->
        (recon [B, C, So, So], mask [B, So, So], view_depth [B, So, So]); see :func:`warp_canonical`."""
        return warp_canonical(image, depth, view, self.cfg, out_size)

    def render(
        self, albedo: Tensor, depth: Tensor, light_raw: Tensor, view: Tensor, out_size: int | None = None
    ) -> RenderResult:
        """Shade the canonical albedo and depth, then show them from ``view`` at ``out_size`` (default H)."""
        ambient, diffuse, direction = light_from_raw(light_raw, self.cfg)
        normals = depth_to_normals(depth, self.cfg.fov_deg)
        canonical_image, shading = shade(albedo, normals, ambient, diffuse, direction)
        image, mask, view_depth = warp_canonical(canonical_image, depth, view, self.cfg, out_size)
        return RenderResult(image, mask, view_depth, shading, normals, canonical_image)

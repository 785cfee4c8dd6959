"""The photometric error of a textured surface against photos: what the test-time fits minimise
(:mod:`lap_model.inference.collection_fit`, :mod:`lap_model.phototexture.register`)."""

from __future__ import annotations

import torch
from torch import Tensor

from ..config import RendererConfig
from .shading import lambertian_shading
from .warp import warp_canonical


def face_region(face: Tensor, depth: Tensor, views: Tensor, cfg: RendererConfig) -> Tensor:
    """(N, 1, S, S) 0 / 1: the canonical ``face`` (1, 1, S, S) in [0, 1] seen through ``depth`` (1 or N,
    S, S) from ``views`` (N, 6, raw in ``cfg``'s units), where the surface covers.  A fit keeps the
    region of its starting views, so that it cannot shrink its own region."""
    n, size = views.shape[0], face.shape[-1]
    with torch.no_grad():
        seen, covered, _ = warp_canonical(face.expand(n, 1, size, size).contiguous(),
                                          depth.expand(n, size, size).contiguous(), views, cfg)  # fmt: skip
    return ((seen > 0.5) & covered[:, None]).float()


def tint_gains(delta: Tensor, step: float) -> Tensor:
    """(N, 3) per-channel gains exp(step * (delta - its mean)): a tint of geometric mean 1, so that the
    brightness stays the light's (or the two would trade)."""
    return torch.exp(step * (delta - delta.mean(-1, keepdim=True)))


def rebuild_error(
    albedo: Tensor, normals: Tensor, depth: Tensor, light: tuple[Tensor, Tensor, Tensor], tint: Tensor,
    views: Tensor, cfg: RendererConfig, photos: Tensor, region: Tensor,
) -> Tensor:
    """The mean absolute error per channel, over ``region``, of each photo rebuilt from the shared
    albedo and surface under its own light, tint and view.

    albedo (1, 3, S, S) in [0, 1]; normals (1, S, S, 3) of the surface; depth (1, S, S); light
    (ambient (N, 1), diffuse (N, 1), direction (N, 3)) as :func:`~.shading.light_from_raw` gives them;
    tint (N, 3); views (N, 6) raw in ``cfg``'s units; photos (N, 3, S, S) in [0, 1]; region (N, 1, S, S).
    """
    n, size = photos.shape[0], photos.shape[-1]
    shading = lambertian_shading(normals.expand(n, size, size, 3), *light)
    image = albedo * shading * tint[:, :, None, None]
    recon, covered, _ = warp_canonical(image, depth.expand(n, size, size), views, cfg)
    weight = region * covered[:, None].float()
    return ((recon - photos).abs() * weight).sum() / weight.sum().clamp(min=1.0) / 3

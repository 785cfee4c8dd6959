"""The photometric error of a textured surface against photos: what the test-time fits minimise
(:mod:`lap_model.inference.collection_fit`, :mod:`lap_model.phototexture.register`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor

from ..config import RendererConfig
from .camera import pixels_to_grid_sample_coords, project
from .rasterize import Winners
from .shading import lambertian_shading
from .warp import points_in_view, unwrap_visibility, warp_canonical


@dataclass(frozen=True)
class FitSteps:
    """One Adam unit of each parameter of a test-time fit, the same in the collection fit and in a
    registration: the parameters are offsets counted in these steps, so that one learning rate moves
    an angle, a translation and a light by comparable amounts."""

    angle_deg: float = 1.0  # a view's angles
    translation: float = 0.01  # model units of a view's translation, x, y and z (the face spans about 0.2)
    shading: float = 0.1  # ambient and diffuse
    slope: float = 0.3  # the light direction's x and y slopes
    tint: float = 0.1  # the log of a colour channel's factor (10 %)
    depth: float = 0.01  # model units of the depth residual (the face's relief is about 0.1)

    def view(self, cfg: RendererConfig) -> Tensor:
        """(6,) the step of each raw view value in ``cfg``'s units (its ranges; a range of 0 counts as 1)."""
        ranges = [cfg.xyz_rotation_range_deg] * 3 + [cfg.xy_translation_range] * 2 + [cfg.z_translation_range]
        steps = [self.angle_deg] * 3 + [self.translation] * 3
        return torch.tensor([step / (scale or 1.0) for step, scale in zip(steps, ranges, strict=True)])

    def light(self) -> Tensor:
        """(4,) the step of ambient, diffuse and the two slopes, in their own units (slope units,
        :mod:`lap_model.pose`: both fits move lights in them)."""
        return torch.tensor([self.shading, self.shading, self.slope, self.slope])


FIT_STEPS = FitSteps()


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
    views: Tensor, cfg: RendererConfig, photos: Tensor, region: Tensor, robust: float = 0.0,
    winners: Winners | None = None,
) -> Tensor:
    """The mean absolute error per channel, over ``region``, of each photo rebuilt from the shared
    albedo and surface under its own light, tint and view; with ``robust`` > 0, each pixel's error
    weighted by :func:`cauchy_weights` at that many times its photo's median error.

    albedo (1, 3, S, S) in [0, 1]; normals (1, S, S, 3) of the surface; depth (1, S, S); light
    (ambient (N, 1), diffuse (N, 1), direction (N, 3)) as :func:`~.shading.light_from_raw` gives them;
    tint (N, 3); views (N, 6) raw in ``cfg``'s units; photos (N, 3, S, S) in [0, 1]; region (N, 1, S, S);
    winners: the z-buffer to reuse (:func:`~.warp.view_winners`), default drawn anew.
    """
    n, size = photos.shape[0], photos.shape[-1]
    shading = lambertian_shading(normals.expand(n, size, size, 3), *light)
    image = albedo * shading * tint[:, :, None, None]
    recon, covered, _ = warp_canonical(image, depth.expand(n, size, size), views, cfg, winners=winners)
    weight = region * covered[:, None].float()
    error = (recon - photos).abs().mean(1, keepdim=True)  # (N, 1, S, S)
    total = weight.sum().clamp(min=1.0)
    if robust > 0:
        weight = weight * cauchy_weights(error, weight, robust)
    return (error * weight).sum() / total


def canonical_weight(face: Tensor, depth: Tensor, views: Tensor, cfg: RendererConfig, size: int) -> Tensor:
    """(N, 1, S, S) 0 / 1: where :func:`unwrap_error` compares, the canonical ``face`` (1, 1, S, S) in
    [0, 1] where each view (N, 6) sees the surface ``depth`` (1, S, S) inside its photo of side ``size``.
    Not differentiated: a fit re-estimates it every few steps, as the views and the depth move."""
    n = views.shape[0]
    with torch.no_grad():
        visible = unwrap_visibility(depth.expand(n, *depth.shape[1:]), views, cfg, size)
    return (face > 0.5).float() * visible[:, None]


def unwrap_error(
    albedo: Tensor, normals: Tensor, depth: Tensor, light: tuple[Tensor, Tensor, Tensor], tint: Tensor,
    views: Tensor, cfg: RendererConfig, photos: Tensor, weight: Tensor, robust: float = 0.0,
) -> Tensor:
    """:func:`rebuild_error` compared in the canonical frame: each photo is sampled where the surface's
    points land in it (bilinear) and set against the shaded, tinted albedo, over ``weight`` (N, 1, S, S)
    (:func:`canonical_weight`).  No z-buffer is drawn, so a step costs a fraction of one through the
    rasteriser; the gradient reaches the views and the depth through where the points land (parallax)
    and the normals (shading).  Shapes as :func:`rebuild_error`'s; photos (N, 3, P, P), any side P."""
    n, size = photos.shape[0], photos.shape[-1]
    shading = lambertian_shading(normals.expand(n, *normals.shape[1:]), *light)
    image = albedo * shading * tint[:, :, None, None]
    uv, _ = project(points_in_view(depth.expand(n, *depth.shape[1:]), views, cfg), cfg.fov_deg, size)
    grid = pixels_to_grid_sample_coords(uv, size)
    seen = F.grid_sample(photos, grid, mode="bilinear", padding_mode="border", align_corners=True)
    error = (image - seen).abs().mean(1, keepdim=True)  # (N, 1, S, S)
    total = weight.sum().clamp(min=1.0)
    if robust > 0:
        weight = weight * cauchy_weights(error, weight, robust)
    return (error * weight).sum() / total


def cauchy_weights(error: Tensor, region: Tensor, scale: float) -> Tensor:
    """(N, 1, S, S) in (0, 1]: 1 / (1 + (e / c)^2) for each pixel's error ``error`` (N, 1, S, S), c being
    ``scale`` times the median error of its photo over ``region`` (N, 1, S, S) > 0.  Re-estimated at each
    step and not differentiated (iteratively reweighted): a pixel the surface cannot explain, a hand
    over the mouth, glasses, a cast shadow, pulls a view or the depth no more than a few pixels do,
    whereas under a plain absolute error every pixel pulls equally hard, however wrong it is."""
    with torch.no_grad():
        inside = torch.where(region > 0, error, torch.full_like(error, float("nan"))).flatten(1)
        median = torch.nanmedian(inside, dim=1).values.nan_to_num(1.0).clamp(min=1e-3)
        ratio = error / (scale * median[:, None, None, None])
        return 1.0 / (1.0 + ratio * ratio)


def descend(loss: Callable[[], Tensor], params: Sequence[Tensor], steps: int, lr: float | Sequence[float],
            project: Callable[[], None] | None = None) -> None:  # fmt: skip
    """Adam on ``params`` (leaf tensors, moved in place) minimising ``loss()`` for ``steps`` steps: the
    one optimiser loop of both test-time fits.  ``lr``: one learning rate, or one per parameter.
    ``project`` runs after each step, without grad (a box constraint)."""
    rates = [lr] * len(params) if isinstance(lr, (int, float)) else list(lr)
    if len(rates) != len(params):
        raise ValueError(f"{len(rates)} learning rates for {len(params)} parameters")
    optimiser = torch.optim.Adam([{"params": [p], "lr": rate} for p, rate in zip(params, rates, strict=True)])
    for _ in range(steps):
        value = loss()
        optimiser.zero_grad()
        value.backward()
        optimiser.step()
        if project is not None:
            with torch.no_grad():
                project()

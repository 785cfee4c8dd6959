"""The collection fit: the aggregate fitted to the photos at test time (a documented deviation).

LAP aggregates *amortised*: the networks look at the photos once and guess an ID-consistent depth.
After a short training on 2 cores that guess does not improve with more photos (docs/training.md:
d_c alone is as far from the truth at 6 photos as at 1), although the photos hold what is needed.  So
once the networks have spoken, the personalised face is fitted to every photo of the collection:

* a smooth depth residual shared by all photos (a ``coarse`` x ``coarse`` grid, bicubic), added to d_t;
* a free albedo at the canonical size, shared by all photos (initialised from a_t);
* each photo's view (angles, x, y translation and a depth shift: the networks predict none, their z
  range is 0, but photos are taken nearer or farther; the target's stays 0, it sets the frame's
  scale), light and colour tint (geometric mean 1),

by Adam on the absolute error of each photo in its face region (the canonical face prior seen from its
predicted view, fixed), plus a bending penalty on the residual and a mirror-symmetry penalty on the
residual and the albedo (the canonical frame's symmetry, Unsup3D's premise). The error is *robust*: each
pixel's is Cauchy-weighted against its photo's median error (``CollectionFitConfig.robust``), so that
what the Lambertian surface cannot explain (a hand, glasses, an open mouth, a cast shadow) does not drag
the views and the depth after it (docs/texture.md, "0.7"). The albedo is shared, so what differs between
the photos (the shading under different lights, the parallax of different views) has to be explained by
the shape: photometric stereo and multi-view stereo inside LAP's own Lambertian renderer. With one photo
the albedo absorbs what the shape should explain and the fit hurts (MAD +1.3 %, symmetric albedo and
all; research/README.md, "A symmetric fit"), so it runs from ``CollectionFitConfig.min_photos`` on.

Photos kept out of the texture (the held-out check) never shape the face, but they are *placed*
against it in the same loop: their view, light and tint are fitted with the albedo and depth detached
from their error, so the face comes out exactly as without them and their views sit in its frame.

Everything runs at the canonical size (64 px) whatever the output size R; the residual is upsampled
onto d_t at R.  Nothing here trains the networks: the model is untouched.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from ..config import CollectionFitConfig, RendererConfig
from ..pose import raw_of_slopes, raw_with_depth_shift, shading_of_slopes, slopes_of_raw
from ..renderer import depth_to_normals
from ..renderer.photometric import FIT_STEPS, descend, face_region, rebuild_error, tint_gains
from ..renderer.warp import view_winners


@dataclass(frozen=True)
class CollectionFit:
    """What the fit found, for batch item 0; raw units are the model's (tanh) ones."""

    residual: torch.Tensor  # (1, 1, C, C) the shared depth residual's grid, in FIT_STEPS.depth
    view: torch.Tensor  # (N, 6) raw views (their z is the networks')
    view_z: torch.Tensor  # (N,) each photo's depth shift on top of it, model units (the target's is 0)
    light: torch.Tensor  # (N, 4) raw lights
    error_before: float  # mean absolute error per channel (photos in [0, 1]), shaping photos' face regions
    error_after: float

    def depth_residual(self, size: int) -> torch.Tensor:
        """(1, size, size) the residual in model units, bicubic on the grid."""
        return _residual_at(self.residual, size)


def _residual_at(grid: torch.Tensor, size: int) -> torch.Tensor:
    """(1, size, size) in model units: the residual grid (1, 1, C, C) in steps, bicubic."""
    return FIT_STEPS.depth * F.interpolate(grid, size=(size, size), mode="bicubic", align_corners=True)[:, 0]


@dataclass(frozen=True)
class _Problem:
    photos: torch.Tensor  # (N, 3, S, S) in [0, 1]
    region: torch.Tensor  # (N, 1, S, S) 0 / 1
    depth: torch.Tensor  # (1, S, S) d_t at S
    view: torch.Tensor  # (N, 6) raw, predicted
    light: torch.Tensor  # (N, 4) predicted, in slope units (:mod:`lap_model.pose`; z sign -1)
    cfg: RendererConfig  # the model's camera, raw z in model units (z_translation_range 1)
    shaping: int  # photos [0, shaping) shape the face; the rest are only placed against it
    z_free: torch.Tensor  # (N,) 1, and 0 for the target, whose depth shift stays 0


def fit_collection(out, photos: torch.Tensor, face: np.ndarray, renderer: RendererConfig,
                   cfg: CollectionFitConfig, keep: list[int] | None = None,
                   place: list[int] = ()) -> CollectionFit:  # fmt: skip
    """Fit forward pass ``out``'s target (batch item 0) to its ``photos`` (1, N, 3, S, S) in [-1, 1]
    of indices ``keep`` (default all), ``face`` (S, S) the canonical face prior; see the module
    docstring.  The photos ``place`` are only placed: their view, light and tint are fitted to the face
    the others shape (its albedo and depth detached from their error), so they never shape it; any
    photo in neither keeps its predicted view and light."""
    keep = list(range(photos.shape[1])) if keep is None else list(keep)
    order = keep + [i for i in place if i not in keep]
    problem = _problem(out, photos[:, order], face, renderer, order, len(keep), int(out.target_index[0]))
    n, size = problem.photos.shape[0], problem.photos.shape[-1]
    albedo = F.interpolate(out.target_albedo[:1].detach().float().clone() / 2 + 0.5, size=(size, size),
                           mode="area").clamp(0, 1)  # fmt: skip
    # the residual grid, then each photo's view (angles, x, y, z), light and tint
    shapes = [(1, 1, cfg.coarse, cfg.coarse), (n, 6), (n, 4), (n, 3)]
    deltas = [torch.zeros(shape, requires_grad=True) for shape in shapes]
    with torch.no_grad():
        before = float(_photo_error(problem, albedo, *deltas)[0])
    albedo = _descend(problem, albedo, deltas, cfg)
    with torch.no_grad():
        after = float(_photo_error(problem, albedo, *deltas)[0])
        view, light = _views(problem, deltas[1]), raw_of_slopes(_lights(problem, deltas[2]), renderer)
    all_views, all_lights = out.view[0].detach().float().clone(), out.light[0].detach().float().clone()
    all_z = torch.zeros(all_views.shape[0])  # the shift found, on top of the networks' z
    all_views[order, :5], all_lights[order] = view[:, :5], light
    all_z[order] = view[:, 5] - problem.view[:, 5]
    return CollectionFit(deltas[0].detach(), all_views, all_z, all_lights, before, after)


def _descend(problem: _Problem, albedo: torch.Tensor, deltas: list[torch.Tensor],
             cfg: CollectionFitConfig) -> torch.Tensor:  # fmt: skip
    """The free ``albedo`` (1, 3, S, S) and the shared ``deltas`` (moved in place) by ``cfg.steps``
    steps of :func:`~lap_model.renderer.photometric.descend`, the views and lights at ``cfg.pose_lr``,
    the rest at ``cfg.lr``.  Returns the albedo found."""
    albedo = albedo.detach().clone().requires_grad_(True)
    winners, step = [None], [0]

    def loss() -> torch.Tensor:
        if step[0] % cfg.zbuffer_every == 0:
            winners[0] = _winners(problem, *deltas)
        step[0] += 1
        errors = _photo_error(problem, albedo, *deltas, robust=cfg.robust, winners=winners[0])
        penalties = cfg.smooth * _bending(deltas[0]) + asymmetry_penalty(deltas[0], albedo, cfg)
        return sum(errors) + penalties

    clamp = lambda: albedo.clamp_(0.0, 1.0)  # noqa: E731
    # albedo, residual, views, lights, tints
    descend(loss, [albedo, *deltas], cfg.steps, [cfg.lr, cfg.lr, cfg.pose_lr, cfg.pose_lr, cfg.lr], clamp)
    return albedo.detach()


def _problem(out, photos: torch.Tensor, face: np.ndarray, renderer: RendererConfig,
             order: list[int], shaping: int, target: int) -> _Problem:  # fmt: skip
    size = photos.shape[-1]
    # clones: the forward pass ran in inference mode, and its tensors cannot enter autograd
    images = (photos[0].detach().float().clone() / 2 + 0.5).clamp(0, 1)
    depth = out.target_depth[:1, None].detach().float().clone()
    depth = F.interpolate(depth, size=(size, size), mode="area")[:, 0]
    view, light = out.view[0, order].detach().float().clone(), out.light[0, order].detach().float().clone()
    light = slopes_of_raw(light, renderer)
    # The networks predict no depth shift (the shipped z range is 0), so photos at other distances from
    # the camera than the target's, a few per cent bigger or smaller, cannot be matched by any view: the
    # fit gives each photo one, in model units (raw z in a camera of z range 1), on top of the networks'
    # z, with the target's kept (it sets the frame's scale).
    view, cfg = raw_with_depth_shift(view, renderer)
    region = face_region(torch.from_numpy(face.astype(np.float32))[None, None], depth, view, cfg)
    z_free = torch.tensor([0.0 if i == target else 1.0 for i in order])
    return _Problem(images, region, depth, view, light, cfg, shaping, z_free)


def _views(problem: _Problem, delta: torch.Tensor) -> torch.Tensor:
    """(N, 6) raw views in ``problem.cfg``: the predicted ones moved by ``delta`` (N, 6) (angles, x, y,
    z; the target's z stays the networks')."""
    delta = torch.cat([delta[:, :5], delta[:, 5:] * problem.z_free[:, None]], 1)
    return problem.view + delta * FIT_STEPS.view(problem.cfg)


def _lights(problem: _Problem, delta: torch.Tensor) -> torch.Tensor:
    """(N, 4) slope-unit lights: the predicted ones moved by ``delta`` (N, 4), ambient and diffuse kept
    in [0, 1]."""
    light = problem.light + delta * FIT_STEPS.light()
    return torch.cat([light[:, :2].clamp(0.0, 1.0), light[:, 2:]], 1)


def _winners(problem: _Problem, residual, view_delta, light_delta, tint_delta) -> list:
    """[shaping, placed]: the z-buffer winners of each group's render at the current depth and views."""
    with torch.no_grad():
        depth = problem.depth + _residual_at(residual, problem.depth.shape[-1])
        views = _views(problem, view_delta)
        return [view_winners(depth.expand(len(views[g]), *depth.shape[1:]), views[g], problem.cfg)
                if len(views[g]) else None for g in _groups(problem)]  # fmt: skip


def _groups(problem: _Problem) -> list[slice]:
    return [slice(0, problem.shaping), slice(problem.shaping, None)]


def _photo_error(problem: _Problem, albedo, residual, view_delta, light_delta, tint_delta,
                 robust: float = 0.0, winners: list | None = None) -> list:  # fmt: skip
    """[shaping, placed (when there are)]: the mean absolute error per channel of the shaping photos
    rebuilt from the shared albedo and depth under their own view, light and tint, over their face
    regions (Cauchy-weighted with ``robust`` > 0: :func:`~lap_model.renderer.photometric.rebuild_error`);
    then the same for the placed photos, the albedo and depth detached, so that their error moves only
    their own view, light and tint."""
    depth = problem.depth + _residual_at(residual, problem.depth.shape[-1])
    normals = depth_to_normals(depth, problem.cfg.fov_deg)
    ambient, diffuse, direction = shading_of_slopes(_lights(problem, light_delta), -1.0)
    tint, views = tint_gains(tint_delta, FIT_STEPS.tint), _views(problem, view_delta)
    surfaces = [(albedo, normals, depth), (albedo.detach(), normals.detach(), depth.detach())]
    winners = winners or [None, None]
    return [rebuild_error(*surface, (ambient[g], diffuse[g], direction[g]), tint[g], views[g], problem.cfg,
                          problem.photos[g], problem.region[g], robust, zbuffer)  # fmt: skip
            for surface, g, zbuffer in zip(surfaces, _groups(problem), winners, strict=True) if len(views[g])]


def _bending(residual: torch.Tensor) -> torch.Tensor:
    """The mean squared discrete Laplacian of the residual's grid (a smooth residual costs little)."""
    r = residual[0, 0]
    lap = 4 * r[1:-1, 1:-1] - r[:-2, 1:-1] - r[2:, 1:-1] - r[1:-1, :-2] - r[1:-1, 2:]
    return lap.square().mean()


def asymmetry_penalty(residual: torch.Tensor, albedo: torch.Tensor, cfg: CollectionFitConfig) -> torch.Tensor:
    """The mirror-asymmetry penalty of the residual grid (1, 1, C, C; mean square) and the albedo
    (1, 3, S, S; mean absolute), each about the canonical frame's vertical centre line."""
    depth = (residual - residual.flip(-1)).square().mean()
    return cfg.symmetry_depth * depth + cfg.symmetry_albedo * (albedo - albedo.flip(-1)).abs().mean()


def apply_fit(model, out, fit: CollectionFit):
    """``out`` (a :class:`~lap_model.model_output.LAPOutput`) with the fitted depth, views and lights, the
    target re-rendered through the model's own renderer (batch item 0 only)."""
    resolution = out.target_depth.shape[-1]
    depth = out.target_depth[:1] + fit.depth_residual(resolution).to(out.target_depth)
    target = int(out.target_index[0])
    view_t, light_t = fit.view[target : target + 1], fit.light[target : target + 1]
    result = model.renderer.render(out.target_albedo[:1], depth, light_t, view_t, resolution)
    return dataclasses.replace(
        out, view=fit.view[None], view_z=fit.view_z[None], light=fit.light[None], target_depth=depth,
        target_view=view_t, target_light=light_t, target_normal=result.normals,
        target_shading=result.shading, target_recon=result.image, target_mask=result.mask,
        target_view_depth=result.view_depth,
    )  # fmt: skip


def fitted_output(model, out, photos: torch.Tensor, cfg: CollectionFitConfig | None, exclude=()):
    """(out, (error before, error after)) after the collection fit, or (out, None) when ``cfg`` is None
    or fewer than ``cfg.min_photos`` photos take part.  ``model`` the LAPModel that made ``out`` from
    ``photos`` (1, N, 3, S, S) in [-1, 1]; ``exclude``: photos that do not shape the face (those kept
    out of the texture: a held-out photo must not shape the face it is checked against).  They are
    still placed against it: their views and lights are fitted to the face the others shape, so that
    they sit in its frame (the networks' views do not, once the fit has moved the others')."""
    from .face_region import canonical_face_mask

    keep = [i for i in range(photos.shape[1]) if i not in set(exclude)]
    if cfg is None or len(keep) < cfg.min_photos:
        return out, None
    size = photos.shape[-1]
    with torch.inference_mode(False), torch.enable_grad():
        fit = fit_collection(out, photos, canonical_face_mask(size), model.cfg.renderer, cfg, keep,
                             place=sorted(set(exclude) - set(keep)))
    with torch.inference_mode():
        return apply_fit(model, out, fit), (fit.error_before, fit.error_after)

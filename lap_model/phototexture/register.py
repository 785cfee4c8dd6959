"""Register a photo to a finished asset: the view, light and colour tint under which the asset's texture,
on its surface, looks most like the photo (analysis by synthesis).

The model predicts each photo's view and light from that photo alone, a few degrees off in its own way
(``research/pose_errors.py``).  Once the asset exists, a photo can be fitted to it instead: 13 numbers
(3 angles, 3 translations, ambient, diffuse, the light's two slopes, and a tint's 3 channels of
geometric mean 1, as the brightness is the light's) by a few Adam steps on the mean absolute error in
the face region.  The error is compared in the canonical frame: the photo sampled where the surface's
points land in it, against the texture shaded and tinted (``renderer.photometric.unwrap_error``; no
z-buffer per step, so a step costs a third of one through the rasteriser).  The error a Registration
reports is the rendered one, in the photo.  The texture and the depth stay fixed, so a registration
cannot repaint the face: it can only move, light and tint it.  This is the held-out-photo check's
second row (a photo the texture never saw, registered, then rendered) and the way to place a new
photo of the person against an existing asset.

The face region is the canonical face prior, where the photo sees the surface; the reported error's is
the prior seen from the photo's *starting* view, kept fixed while the view moves, so that the fit
cannot shrink its own region.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch

from ..config import RendererConfig
from ..errors import ConfigError
from ..pose import light_of_slopes, light_slopes, shading_of_slopes, view_of_units, view_units
from ..renderer.photometric import (
    FIT_STEPS,
    canonical_weight,
    descend,
    face_region,
    rebuild_error,
    tint_gains,
    unwrap_error,
)
from ..results import Light, View
from ..surface import surface_depth

# Adam steps at the reconstruction's resolution, compared in the canonical frame: 60 leave about half a
# degree of a 3-degree offset at 64 and 128 px (tests), where 100 through the rasteriser left 0.5 at 64.
REGISTER_STEPS = 60
REGISTER_LR = 0.1
VISIBILITY_EVERY = 10  # steps between redraws of the photo's z-buffer (which canonical pixels it sees)
_VIEW_STEPS = FIT_STEPS.view(RendererConfig().in_view_units())  # degrees and model units


@dataclass(frozen=True)
class Registration:
    view: View
    light: Light
    tint: tuple[float, float, float]  # per channel, multiplies the render; geometric mean 1
    error_before: float  # mean absolute error per channel in the face region, at the starting view and light
    error_after: float
    steps: int


@dataclass(frozen=True)
class _Scene:
    """The fixed half of the fit, as tensors at the reconstruction's resolution R."""

    texture: torch.Tensor  # (1, 3, R, R) the texture at R
    normals: torch.Tensor  # (1, R, R, 3) unit normals of the surface, camera space
    depth: torch.Tensor  # (1, R, R) the texture's surface (filled depth)
    photo: torch.Tensor  # (1, 3, R, R)
    region: torch.Tensor  # (1, 1, R, R) the face region in the photo, 0 / 1
    cfg: RendererConfig  # raw views in degrees (:meth:`RendererConfig.in_view_units`)
    light_sign: float  # the sign of the light's z (towards the camera: -1)
    face: torch.Tensor  # (1, 1, R, R) the canonical face prior (all ones without one)


def register_photo(rec, crop: np.ndarray, view: View | None = None, light: Light | None = None,
                   steps: int = REGISTER_STEPS) -> Registration:
    """Fit ``crop`` (R, R, 3) float in [0, 1], a photo cropped at the reconstruction's resolution
    (``prepare_photo(path, rec.resolution, ...).crop``), to the asset ``rec`` (a Reconstruction with a
    texture), starting from ``view`` and ``light`` (default: the target's).  ConfigError if the crop
    does not fit the reconstruction."""
    view, light = view or rec.view, light or rec.light
    scene = _scene(rec, crop, view)
    params = [torch.zeros(6, requires_grad=True), torch.zeros(4, requires_grad=True),
              torch.zeros(3, requires_grad=True)]  # fmt: skip
    start = _start(view, light)
    with torch.no_grad():
        before = float(_error(scene, *_unpack(start, params)))
    descend(_canonical_loss(scene, start, params), params, steps, REGISTER_LR)
    with torch.no_grad():
        raw_view, light_params, tint = _unpack(start, params)
        after = float(_error(scene, raw_view, light_params, tint))
    return Registration(view_of_units(raw_view), light_of_slopes(light_params, scene.light_sign),
                        tuple(float(g) for g in tint), before, after, int(steps))  # fmt: skip


def _canonical_loss(scene: _Scene, start, params):
    """The loss the registration descends: the error compared in the canonical frame
    (:func:`~lap_model.renderer.photometric.unwrap_error`), its visibility redrawn every
    ``VISIBILITY_EVERY`` steps.  A step costs a third of one through the rasteriser, and lands as
    close (tests/model/test_phototexture_register.py)."""
    weight, step = [None], [0]

    def loss() -> torch.Tensor:
        raw_view, light, tint = _unpack(start, params)
        if step[0] % VISIBILITY_EVERY == 0:
            size = scene.photo.shape[-1]
            weight[0] = canonical_weight(scene.face, scene.depth, raw_view[None], scene.cfg, size)
        step[0] += 1
        return _error(scene, raw_view, light, tint, weight=weight[0])

    return loss


def render_registered(rec, registration: Registration) -> tuple[np.ndarray, np.ndarray]:
    """The asset rendered as the registration found the photo: (image (R, R, 3) in [0, 1], covered (R, R))."""
    from . import render_photo

    image, covered = render_photo(rec.texture, rec.texture_normal, rec.depth, rec.face_mask,
                                  registration.light, registration.view, rec.fov_deg, rec.rot_center_depth)
    return np.clip(image * np.asarray(registration.tint, np.float32), 0.0, 1.0), covered


def _scene(rec, crop: np.ndarray, view: View) -> _Scene:
    resolution = rec.resolution
    if rec.texture is None or rec.texture_normal is None:
        raise ConfigError("register_photo needs a reconstruction with a texture")
    crop = np.asarray(crop, dtype=np.float32)
    if crop.shape != (resolution, resolution, 3):
        raise ConfigError(f"register_photo: the crop is {crop.shape}, the reconstruction needs "
                          f"({resolution}, {resolution}, 3) (prepare_photo at resolution {resolution})")
    cfg = RendererConfig(fov_deg=rec.fov_deg, rot_center_depth=rec.rot_center_depth).in_view_units()
    normals = cv2.resize(rec.texture_normal, (resolution, resolution), interpolation=cv2.INTER_AREA)
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-6)
    texture = cv2.resize(np.ascontiguousarray(rec.texture, dtype=np.float32), (resolution, resolution),
                         interpolation=cv2.INTER_AREA)  # fmt: skip
    depth = torch.tensor(surface_depth(rec.depth, rec.face_mask))[None]  # a copy: the surface is read-only
    region = _face_region(rec, depth, _start(view, rec.light)[0], cfg)
    photo = _chw(np.clip(crop, 0.0, 1.0))
    sign = light_slopes(rec.light)[1]
    face = _face(rec, depth)
    return _Scene(_chw(texture), torch.from_numpy(normals)[None], depth, photo, region, cfg, sign, face)


def _chw(image: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(image.transpose(2, 0, 1)))[None]


def _face(rec, depth: torch.Tensor) -> torch.Tensor:
    if rec.face_mask is None:
        return torch.ones((1, 1, *depth.shape[1:]))
    return torch.from_numpy(rec.face_mask.astype(np.float32))[None, None]


def _face_region(rec, depth: torch.Tensor, raw_view: torch.Tensor, cfg: RendererConfig) -> torch.Tensor:
    """(1, 1, R, R): the canonical face prior seen from the starting view, where the surface covers."""
    return face_region(_face(rec, depth), depth, raw_view[None], cfg)


def _start(view: View, light: Light) -> tuple[torch.Tensor, torch.Tensor]:
    """(the view in view units (6,), the light in slope units (4,)): where the fit starts."""
    return view_units(view), light_slopes(light)[0]


def _unpack(start, params) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    (raw, light), (dv, dl, dg) = start, params
    return raw + dv * _VIEW_STEPS, light + dl * FIT_STEPS.light(), tint_gains(dg, FIT_STEPS.tint)


def _error(scene: _Scene, raw_view: torch.Tensor, light: torch.Tensor, tint: torch.Tensor,
           weight: torch.Tensor | None = None) -> torch.Tensor:
    """The mean absolute error per channel in the face region, of the texture shaded, tinted and seen
    from ``raw_view``: in the photo (rendered; the error a Registration reports), or, with the canonical
    ``weight`` (1, 1, R, R), in the canonical frame (the photo sampled on the surface)."""
    lights = shading_of_slopes(light[None], scene.light_sign)
    if weight is not None:
        return unwrap_error(scene.texture, scene.normals, scene.depth, lights, tint[None], raw_view[None],
                            scene.cfg, scene.photo, weight)  # fmt: skip
    return rebuild_error(scene.texture, scene.normals, scene.depth, lights, tint[None], raw_view[None],
                         scene.cfg, scene.photo, scene.region)  # fmt: skip

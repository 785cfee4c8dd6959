"""Output conversion: the model's tensors -> the numpy :class:`~lap_model.results.Reconstruction`."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
import torch

from ..config import ModelConfig
from ..pose import light_of_raw, view_of_raw
from ..results import Light, Reconstruction, View
from .loading import LoadedModel
from .preparation import PreparedPhoto

# ---------------------------------------------------------------------------------------------------
# Output conversion


def image_of(tensor: torch.Tensor) -> np.ndarray:
    """(3, H, W) in [-1, 1] -> (H, W, 3) float32 in [0, 1]."""
    return np.ascontiguousarray(
        (tensor.detach().float().clamp(-1, 1) / 2 + 0.5).permute(1, 2, 0).cpu().numpy()
    )


def _numpy(tensor: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(tensor.detach().float().cpu().numpy())


def photo_views(out, config: ModelConfig) -> tuple[tuple[View, ...], tuple[Light, ...]]:
    """Every photo's View (with the fit's depth shift: the one place it is added) and Light, batch
    item 0 of a forward pass: the Reconstruction's ``views`` and ``lights``, and what the photo texture
    projects the photos with."""
    count = out.view.shape[1]
    views = tuple(view_of_raw(out.view[0, i], config.renderer, out.depth_shift(i)) for i in range(count))
    return views, tuple(light_of_raw(out.light[0, i], config.renderer) for i in range(count))


def face_masks(out, resolution: int, config: ModelConfig) -> tuple[np.ndarray, np.ndarray]:
    """The canonical face prior at R, and the same region seen from the target's predicted view."""
    from ..renderer import view_to_rt
    from ..renderer.warp import sample_canonical
    from .face_region import canonical_face_mask

    canonical = canonical_face_mask(resolution)
    prior = torch.from_numpy(canonical.astype(np.float32))[None, None].to(out.target_depth)
    with torch.no_grad():  # the target's render already z-buffered this depth from this view
        rotation, translation = view_to_rt(out.target_view[:1], config.renderer)
        warped, _ = sample_canonical(prior, out.target_view_depth[:1], out.target_mask[:1], rotation,
                                     translation, config.renderer)  # fmt: skip
    return canonical.copy(), _numpy(warped[0, 0]) > 0.5


def to_reconstruction(
    out, prepared: Sequence[PreparedPhoto], target: int, resolution: int, loaded: LoadedModel, textured: dict,
) -> Reconstruction:
    """The numpy Reconstruction of batch item 0 of a forward pass, with its texture fields
    (:func:`lap_model.inference.stages.texture`)."""
    mask = _numpy(out.target_mask[0]).astype(bool)
    face_mask, face_view = face_masks(out, resolution, loaded.config)
    face_view &= mask
    depth_view = _numpy(out.target_view_depth[0])
    depth_view[~face_view] = np.nan
    crops = tuple(p.info for p in prepared)
    warnings = tuple(w for c in crops for w in c.warnings)
    albedo = image_of(out.target_albedo[0])
    views, lights = photo_views(out, loaded.config)
    return Reconstruction(
        resolution=resolution,
        canonical_depth=_numpy(out.canon_depth[0]),
        canonical_albedo=image_of(out.canon_albedo[0]),
        depth=_numpy(out.target_depth[0]),
        albedo=albedo,
        normal=_numpy(out.target_normal[0]),
        confidence=_numpy(out.target_conf[0, 0]),
        light=light_of_raw(out.target_light[0], loaded.config.renderer),
        view=view_of_raw(out.target_view[0], loaded.config.renderer),
        depth_view=depth_view.astype(np.float32),
        mask_view=mask,
        rerender=image_of(out.target_recon[0]),
        shading=_numpy(out.target_shading[0, 0]),
        image=prepared[target].crop,
        photo_weights=_numpy(out.photo_weights[0]),
        target_index=target,
        crops=crops,
        fov_deg=float(loaded.config.renderer.fov_deg),
        rot_center_depth=float(loaded.config.renderer.rot_center_depth),
        model_id=loaded.model_id,
        model_version=loaded.version,
        warnings=warnings,
        face_mask=face_mask,
        face_mask_view=face_view,
        **textured,
        views=views,
        lights=lights,
    )


def with_prior(rec: Reconstruction, landmark_prior) -> Reconstruction:
    """The landmark prior the model stood on, for showing beside its result (None without one)."""
    if landmark_prior is None:
        return rec
    return dataclasses.replace(
        rec,
        prior_depth=landmark_prior.depth.copy(),
        prior_mask=landmark_prior.mask.copy(),
        prior_found=landmark_prior.found.copy(),
    )



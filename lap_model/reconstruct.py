"""The public API: photos of one person in, a :class:`~lap_model.results.Reconstruction` out.

    from lap_model.reconstruct import load_model, reconstruct
    model = load_model()                      # the shipped weights (or load_model("my.safetensors"))
    rec = reconstruct(["a.jpg", "b.jpg"], target=0, resolution=128, model=model)

Every photo of the call is one collection (the same person): the model aggregates them into one
ID-consistent face, then personalises it to the target photo.  ``reconstruct_all`` takes each photo
as the target in turn.  Errors are :mod:`lap_model.errors` types whose message names the file.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Sequence

import torch

from .config import CollectionFitConfig
from .errors import ConfigError
from .inference.collection_fit import fitted_output
from .inference.conversion import _to_reconstruction, _with_prior
from .inference.loading import LoadedModel, check_device, load_model, wrap_model
from .inference.preparation import (
    PreparedPhoto,
    _as_list,
    _photo_tensor,
    _prepare_all,
    _prior_tensors,
    _set_prior,
    _target_tensor,
    _valid,
    prepare_photo,
)
from .inference.progress import ProgressCallback
from .inference.progress import Steps as _Steps
from .inference.refinement import DEFAULT_REFINE_LR, _prior_labels, refine_model
from .phototexture import TextureOptions
from .phototexture.register import Registration, register_photo, render_registered
from .results import Reconstruction
from .timing import StageClock

__all__ = [
    "DEFAULT_REFINE_LR", "LoadedModel", "PreparedPhoto", "ProgressCallback", "Registration", "check_device",
    "load_model", "prepare_photo", "reconstruct", "reconstruct_all", "refine_model", "register_photo",
    "render_registered", "wrap_model", "_photo_tensor",
    "_predict", "_prior_labels", "_to_reconstruction",
]  # fmt: skip


# ---------------------------------------------------------------------------------------------------
# Public entry points


def _check_resolution(loaded: LoadedModel, resolution: int) -> None:
    """ConfigError unless the model serves ``resolution`` (its own refiner, or a smaller one upsampled)."""
    loaded.model.refine_size(resolution)


def _predict(loaded: LoadedModel, photo_tensor: torch.Tensor, target: int, resolution: int, prior=None):
    with torch.inference_mode():
        return loaded.model(
            photo_tensor, target_index=target, resolution=resolution, render_set=False, prior=prior,
            render_flip=False,
        )  # fmt: skip


def reconstruct_all(
    photos,
    resolution: int = 128,
    detect: bool = True,
    refine_steps: int = 0,
    model: LoadedModel | None = None,
    device: str = "cpu",
    progress: ProgressCallback | None = None,
    cancel: threading.Event | None = None,
    targets: Sequence[int] | None = None,
    refine_lr: float = DEFAULT_REFINE_LR,
    texture: str = "photos",
    texture_size: int = 512,
    texture_exclude: Sequence[int] = (),
    texture_denoise: float | None = None,
    timings: dict[str, float] | None = None,
    collection_fit: bool | CollectionFitConfig = True,
) -> list[Reconstruction]:
    """One :class:`Reconstruction` per photo (or per index of ``targets``), each the target in turn;
    photos are loaded and cropped (and the model refined) once.  ``texture``: "photos" (default,
    :mod:`lap_model.phototexture`) or "model" (the network's albedo), ``texture_size`` 16 to 2048,
    ``texture_exclude`` photos left out of it (the held-out check), ``texture_denoise`` how hard each
    photo's sensor noise is kept out of it (None: the default; 0 keeps the photos' grain; at most 8).
    ``device``: where the shipped model loads when ``model`` is None (a given model runs where it is).
    ``timings`` gets each stage's seconds ("load model", "load photos", "detect", "model"), as does
    every result.  ``collection_fit``: fit the face to every photo once the networks have spoken
    (:mod:`lap_model.inference.collection_fit`; from 3 photos on; a config tunes it, False: off)."""
    steps = _Steps(progress, cancel)
    steps.check()
    clock = StageClock(timings)
    with clock.stage("load model"):
        loaded = model if model is not None else load_model(device=device)
    # a given model runs where it is (never moved behind its owner's back): its device wins
    device = next(loaded.model.parameters()).device
    _check_settings(loaded, resolution, refine_steps)
    sources = _as_list(photos)
    count = len(sources)
    options = TextureOptions.checked(texture, texture_size, texture_exclude, count, texture_denoise)
    fit_config = _fit_config(collection_fit)
    targets = list(range(count)) if targets is None else [int(t) for t in _valid(targets, count)]
    prepared = _prepare_all(sources, resolution, detect, steps, span=0.2, clock=clock)
    started = time.perf_counter()  # "model": all that follows (refinement and texture included)
    photo_tensor = _photo_tensor(prepared, loaded.config.network.image_size, device)
    landmark_prior = _set_prior(prepared, loaded.config)
    prior = _prior_tensors(landmark_prior, device)
    if refine_steps > 0:
        target_tensors = [_target_tensor(p, device) for p in prepared]
        loaded = refine_model(
            loaded, photo_tensor, target_tensors, refine_steps, resolution, refine_lr, steps, span=(0.2, 0.8),
            prior=prior,
        )  # fmt: skip
    start = 0.8 if refine_steps > 0 else 0.2
    results = []
    for k, t in enumerate(targets):
        steps.report(start + (1 - start) * k / len(targets), f"reconstructing photo {t + 1}/{len(prepared)}")
        results.append(_reconstruct_target(loaded, prepared, photo_tensor, t, resolution,
                                           (prior, landmark_prior), options, fit_config))  # fmt: skip
    steps.report(1.0, "done")
    clock.add("model", started)
    return [dataclasses.replace(rec, timings=dict(clock.seconds)) for rec in results]


def _check_settings(loaded, resolution: int, refine_steps: int) -> None:
    _check_resolution(loaded, resolution)
    if refine_steps < 0:
        raise ConfigError(f"refine_steps must be >= 0, not {refine_steps}")


def _reconstruct_target(loaded, prepared, photo_tensor, target: int, resolution: int, priors, options,
                        fit_config) -> Reconstruction:
    """One target: the forward pass, the collection fit, the Reconstruction (priors: tensors, numpy)."""
    out = _predict(loaded, photo_tensor, target, resolution, priors[0])
    out, fit_error = fitted_output(loaded.model, out, photo_tensor, fit_config, options.exclude)
    rec = _to_reconstruction(out, prepared, target, resolution, loaded, options)
    return dataclasses.replace(_with_prior(rec, priors[1]), fit_error=fit_error)


def reconstruct(
    photos,
    target: int = 0,
    resolution: int = 128,
    detect: bool = True,
    refine_steps: int = 0,
    model: LoadedModel | None = None,
    device: str = "cpu",
    progress: ProgressCallback | None = None,
    cancel: threading.Event | None = None,
    refine_lr: float = DEFAULT_REFINE_LR,
    texture: str = "photos",
    texture_size: int = 512,
    texture_exclude: Sequence[int] = (),
    texture_denoise: float | None = None,
    timings: dict[str, float] | None = None,
    collection_fit: bool | CollectionFitConfig = True,
) -> Reconstruction:
    """Reconstruct the face of photo ``target`` of a collection of photos of one person (N >= 1).

    ``photos``: one path or (H, W, 3) array, or a list of them.  ``progress(fraction, message)`` is
    called between steps; setting ``cancel`` stops at the next step with :class:`CancelledError`.
    """
    return reconstruct_all(
        photos, resolution, detect, refine_steps, model, device, progress, cancel, [target], refine_lr,
        texture=texture, texture_size=texture_size, texture_exclude=texture_exclude,
        texture_denoise=texture_denoise, timings=timings, collection_fit=collection_fit,
    )[0]


def _fit_config(collection_fit) -> CollectionFitConfig | None:
    if isinstance(collection_fit, CollectionFitConfig):
        return collection_fit
    if isinstance(collection_fit, bool):
        return CollectionFitConfig() if collection_fit else None
    raise ConfigError(f"collection_fit must be True, False or a CollectionFitConfig, not {collection_fit!r}")

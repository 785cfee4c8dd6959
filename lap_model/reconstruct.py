"""The public API: photos of one person in, a :class:`~lap_model.results.Reconstruction` out.

    from lap_model.reconstruct import load_model, reconstruct
    model = load_model()                      # the shipped weights (or load_model("my.safetensors"))
    rec = reconstruct(["a.jpg", "b.jpg"], target=0, resolution=128, model=model)

Every photo of the call is one collection (the same person): the model aggregates them into one
ID-consistent face, then personalises it to the target photo.  ``reconstruct_all`` takes each photo
as the target in turn.  What a reconstruction is asked for is one
:class:`~lap_model.config.ReconstructOptions` (``options=``), or its fields as keywords, which override
it.  Both compose the public stages of :mod:`lap_model.inference.stages` (``prepare -> predict -> fit
-> texture -> convert``), re-exported here.  Errors are :mod:`lap_model.errors` types whose message
names the file.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Sequence

from .config import ReconstructOptions
from .errors import ConfigError
from .inference.loading import LoadedModel, check_device, load_model, wrap_model
from .inference.preparation import PreparedPhoto, as_list, prepare_photo, target_tensor, valid_targets
from .inference.progress import ProgressCallback, Steps
from .inference.refinement import DEFAULT_REFINE_LR, prior_labels, refine_model
from .inference.stages import PreparedSet, convert, fit, fit_config, predict, prepare, texture
from .phototexture import TextureOptions
from .phototexture.register import Registration, register_photo, render_registered
from .results import Reconstruction
from .timing import StageClock

__all__ = [
    "DEFAULT_REFINE_LR", "LoadedModel", "PreparedPhoto", "PreparedSet", "ProgressCallback", "Registration",
    "ReconstructOptions", "check_device", "convert", "fit", "load_model", "predict", "prepare",
    "prepare_photo", "prior_labels", "reconstruct", "reconstruct_all", "refine_model", "register_photo",
    "render_registered", "texture", "wrap_model",
]  # fmt: skip


# ---------------------------------------------------------------------------------------------------
# Public entry points


def options_with(options: ReconstructOptions | None, overrides: dict) -> ReconstructOptions:
    """``options`` (None: the defaults) with the keyword overrides of a call; TypeError naming an
    unknown one, as a misspelt keyword of any function would."""
    names = {f.name for f in dataclasses.fields(ReconstructOptions)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise TypeError(f"unexpected keyword argument {unknown[0]!r} (ReconstructOptions has "
                        f"{', '.join(sorted(names))})")
    return dataclasses.replace(options or ReconstructOptions(), **overrides)


def reconstruct_all(photos, options: ReconstructOptions | None = None, *, model: LoadedModel | None = None,
                    progress: ProgressCallback | None = None, cancel: threading.Event | None = None,
                    targets: Sequence[int] | None = None, timings: dict[str, float] | None = None,
                    **overrides) -> list[Reconstruction]:  # fmt: skip
    """One :class:`Reconstruction` per photo (or per index of ``targets``), each the target in turn;
    photos are loaded and cropped (and the model refined) once.  ``options`` and its keyword overrides
    (:class:`~lap_model.config.ReconstructOptions`): ``resolution``, ``detect``, ``refine_steps``,
    ``refine_lr``; ``texture``: "photos" (:mod:`lap_model.phototexture`) or "model" (the network's
    albedo), ``texture_size`` 16 to 2048, ``texture_exclude`` photos left out of it (the held-out
    check), ``texture_denoise`` how hard each photo's sensor noise is kept out of it (None: the default;
    0 keeps the photos' grain; at most 8); ``collection_fit``: fit the face to every photo once the
    networks have spoken (:mod:`lap_model.inference.collection_fit`; from 3 photos on; a config tunes
    it, False: off); ``device``: where the shipped model loads when ``model`` is None (a given model runs
    where it is).  ``timings`` gets each stage's seconds ("load model", "load photos", "detect",
    "model"), as does every result."""
    options = options_with(options, overrides)
    steps = Steps(progress, cancel)
    steps.check()
    clock = StageClock(timings)
    with clock.stage("load model"):
        loaded = model if model is not None else load_model(device=options.device)
    _check_settings(loaded, options.resolution, options.refine_steps)
    sources = as_list(photos)
    count = len(sources)
    texturing = TextureOptions.checked(options.texture, options.texture_size, options.texture_exclude, count,
                                       options.texture_denoise)  # fmt: skip
    fitting = fit_config(options.collection_fit)
    targets = list(range(count)) if targets is None else [int(t) for t in valid_targets(targets, count)]
    collection = prepare(sources, loaded, options, steps, clock, span=0.2)
    started = time.perf_counter()  # "model": all that follows (refinement and texture included)
    loaded = _refined(loaded, collection, options, steps)
    start = 0.8 if options.refine_steps > 0 else 0.2
    results = []
    for k, t in enumerate(targets):
        steps.report(start + (1 - start) * k / len(targets), f"reconstructing photo {t + 1}/{count}")
        results.append(_reconstruct_target(loaded, collection, t, options.resolution, texturing, fitting))
    steps.report(1.0, "done")
    clock.add("model", started)
    return [dataclasses.replace(rec, timings=dict(clock.seconds)) for rec in results]


def _check_settings(loaded, resolution: int, refine_steps: int) -> None:
    """ConfigError unless the model serves ``resolution`` (its own refiner, or a smaller one upsampled)
    and ``refine_steps`` is not negative."""
    loaded.model.refine_size(resolution)
    if refine_steps < 0:
        raise ConfigError(f"refine_steps must be >= 0, not {refine_steps}")


def _refined(loaded: LoadedModel, collection: PreparedSet, options: ReconstructOptions, steps: Steps):
    """The model fine-tuned on the collection (``options.refine_steps`` > 0), or ``loaded`` itself."""
    if options.refine_steps <= 0:
        return loaded
    device = collection.tensor.device
    targets = [target_tensor(p, device) for p in collection.photos]
    return refine_model(loaded, collection.tensor, targets, options.refine_steps, options.resolution,
                        options.refine_lr, steps, span=(0.2, 0.8), prior=collection.prior)  # fmt: skip


def _reconstruct_target(loaded, collection: PreparedSet, target: int, resolution: int,
                        texturing: TextureOptions, fitting) -> Reconstruction:  # fmt: skip
    """One target through the stages: predict, fit, texture, convert."""
    out = predict(loaded, collection.tensor, target, resolution, collection.prior)
    out, fit_error = fit(loaded, out, collection.tensor, fitting, texturing.exclude)
    textured = texture(out, collection.photos, target, resolution, loaded, texturing)
    return convert(out, collection.photos, target, resolution, loaded, textured, collection.landmark_prior,
                   fit_error)  # fmt: skip


def reconstruct(photos, target: int = 0, options: ReconstructOptions | None = None, *,
                model: LoadedModel | None = None, progress: ProgressCallback | None = None,
                cancel: threading.Event | None = None, timings: dict[str, float] | None = None,
                **overrides) -> Reconstruction:  # fmt: skip
    """Reconstruct the face of photo ``target`` of a collection of photos of one person (N >= 1).

    ``photos``: one path or (H, W, 3) array, or a list of them.  ``options`` and its keyword overrides
    as for :func:`reconstruct_all`.  ``progress(fraction, message)`` is called between steps; setting
    ``cancel`` stops at the next step with :class:`CancelledError`.
    """
    return reconstruct_all(photos, options, model=model, progress=progress, cancel=cancel, targets=[target],
                           timings=timings, **overrides)[0]  # fmt: skip

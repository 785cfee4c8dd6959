"""The five stages of one reconstruction, each public: ``prepare -> predict -> fit -> texture -> convert``.

:func:`lap_model.reconstruct.reconstruct_all` composes them (with per-subject refinement between
``prepare`` and ``predict`` when asked); benchmarks and tests call them one by one.

* :func:`prepare`: every photo loaded, cropped and landmarked; the networks' input and the landmark prior.
* :func:`predict`: the networks' forward pass for one target (no set rendering, no flip).
* :func:`fit`: the collection fit of that output to every photo (from 3 photos on).
* :func:`texture`: the texture fields (from the photos, or the network's albedo).
* :func:`convert`: the tensors -> the numpy :class:`~lap_model.results.Reconstruction`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from ..config import CollectionFitConfig, ReconstructOptions
from ..errors import ConfigError
from ..phototexture import TextureOptions, texture_fields
from ..results import Reconstruction
from ..timing import StageClock
from .collection_fit import fitted_output
from .conversion import image_of, photo_views, to_reconstruction, with_prior
from .face_region import canonical_face_mask
from .loading import LoadedModel
from .preparation import PreparedPhoto, as_list, landmark_prior, photo_tensor, prepare_all, prior_inputs
from .progress import Steps


@dataclass(frozen=True)
class PreparedSet:
    """A collection ready for the networks: its photos, their input tensor and the landmark prior."""

    photos: tuple[PreparedPhoto, ...]
    tensor: torch.Tensor  # (1, N, 3, S, S) in [-1, 1], S the networks' input size
    landmark_prior: object = None  # lap_model.prior.SetPrior (numpy), None for a model without the prior
    prior: object = None  # the same as the model's tensors (lap_model.prior.PriorInputs)


def prepare(photos, loaded: LoadedModel, options: ReconstructOptions | None = None,
            steps: Steps | None = None, clock: StageClock | None = None, span: float = 0.2) -> PreparedSet:
    """Every photo (paths, arrays or :class:`PreparedPhoto`) prepared at ``options.resolution``, its
    progress over the first ``span``; the set's tensor and prior on the model's device."""
    options = options or ReconstructOptions()
    device = next(loaded.model.parameters()).device
    prepared = prepare_all(as_list(photos), options.resolution, options.detect, steps or Steps(None, None),
                           span=span, clock=clock or StageClock())  # fmt: skip
    tensor = photo_tensor(prepared, loaded.config.network.image_size, device)
    prior = landmark_prior(prepared, loaded.config)
    return PreparedSet(tuple(prepared), tensor, prior, prior_inputs(prior, device))


def predict(loaded: LoadedModel, photos: torch.Tensor, target: int, resolution: int, prior=None):
    """The networks' output (``LAPOutput``) for photo ``target`` of ``photos`` (1, N, 3, S, S), at R =
    ``resolution``: what a reconstruction needs and no more (no set rendering, no flipped render)."""
    with torch.inference_mode():
        return loaded.model(
            photos, target_index=target, resolution=resolution, render_set=False, prior=prior,
            render_flip=False,
        )  # fmt: skip


def fit_config(collection_fit) -> CollectionFitConfig | None:
    """``collection_fit`` as a config (True: the defaults), None when off; ConfigError for anything else."""
    if isinstance(collection_fit, CollectionFitConfig):
        return collection_fit
    if isinstance(collection_fit, bool):
        return CollectionFitConfig() if collection_fit else None
    raise ConfigError(f"collection_fit must be True, False or a CollectionFitConfig, not {collection_fit!r}")


def fit(loaded: LoadedModel, out, photos: torch.Tensor, config: CollectionFitConfig | None,
        exclude: Sequence[int] = ()):  # fmt: skip
    """(output, fit error or None): ``out`` fitted to every photo but ``exclude``
    (:mod:`lap_model.inference.collection_fit`); unchanged when ``config`` is None or the set is small."""
    return fitted_output(loaded.model, out, photos, config, exclude)


def texture(out, photos: Sequence[PreparedPhoto], target: int, resolution: int, loaded: LoadedModel,
            options: TextureOptions | None = None) -> dict:  # fmt: skip
    """The Reconstruction's texture fields (:func:`lap_model.phototexture.texture_fields`), every photo
    seen as the Reconstruction sees it (:func:`.conversion.photo_views`), on the canonical face region."""
    views, lights = photo_views(out, loaded.config)
    face = canonical_face_mask(resolution).copy()
    albedo = image_of(out.target_albedo[0])
    return texture_fields(out, photos, target, loaded.config.renderer, albedo, face, options, views, lights)


def convert(out, photos: Sequence[PreparedPhoto], target: int, resolution: int, loaded: LoadedModel,
            textured: dict | None = None, landmark_prior=None, fit_error=None) -> Reconstruction:  # fmt: skip
    """The numpy Reconstruction of ``out`` with its texture fields (None: :func:`texture` with the
    defaults), the landmark prior it stood on and the fit's error."""
    if textured is None:
        textured = texture(out, photos, target, resolution, loaded)
    rec = to_reconstruction(out, photos, target, resolution, loaded, textured)
    return dataclasses.replace(with_prior(rec, landmark_prior), fit_error=fit_error)

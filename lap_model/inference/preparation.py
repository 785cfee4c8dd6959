"""Preparing photos: load, orient, find and crop each, and the collection's landmark prior and tensors."""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..config import ModelConfig
from ..errors import ConfigError
from ..faces import detect_and_crop
from ..landmarker import GRAPHS
from ..photos import load_photo
from ..results import Crop
from ..timing import StageClock
from .progress import Steps as _Steps


@dataclass(frozen=True)
class PreparedPhoto:
    """One photo loaded, oriented and cropped: what the model sees of it."""

    crop: np.ndarray  # (R, R, 3) float32 in [0, 1] at the reconstruction's resolution
    info: Crop
    image: np.ndarray | None = None  # (H, W, 3) float32, the whole oriented photo (for the texture)



# ---------------------------------------------------------------------------------------------------
# Photos


def _photo_name(source, index: int) -> str:
    return str(source) if isinstance(source, (str, Path)) else f"<array {index}>"


def prepare_photo(
    source, resolution: int, detect: bool = True, index: int = 0, clock: StageClock | None = None
) -> PreparedPhoto:
    """Load, orient and crop one photo (path or array) to (resolution, resolution).

    Raises :class:`PhotoError` / :class:`NoFaceError` naming it.  ``clock`` counts the seconds of
    "load photos" and "detect".
    """
    if isinstance(source, PreparedPhoto):
        return source
    clock = clock or StageClock()
    name = _photo_name(source, index)
    with clock.stage("load photos"):
        image = load_photo(source, name=name)
    with clock.stage("detect"):
        crop, info = detect_and_crop(image, resolution, path=name, detect=detect)
    return PreparedPhoto(crop, info, image)


def as_list(photos) -> list:
    """One photo (path, array, PreparedPhoto) or a non-empty sequence of them, as a list."""
    if isinstance(photos, (str, Path, np.ndarray, PreparedPhoto)):
        return [photos]
    photos = list(photos)
    if not photos:
        raise ConfigError("no photos given: a reconstruction needs at least one photo")
    return photos


def photo_tensor(prepared: Sequence[PreparedPhoto], size: int, device) -> torch.Tensor:
    """(1, N, 3, size, size) in [-1, 1]: every crop resized to the networks' input the way training
    and evaluation resize (torch bilinear with antialiasing), so inference sees what training saw."""
    crops = torch.from_numpy(np.ascontiguousarray(np.stack([p.crop for p in prepared]).transpose(0, 3, 1, 2)))
    if crops.shape[-1] != size:
        crops = torch.nn.functional.interpolate(
            crops, size=(size, size), mode="bilinear", align_corners=False, antialias=True
        )
    return crops[None].to(device) * 2 - 1


def landmark_prior(prepared: Sequence[PreparedPhoto], config: ModelConfig):
    """The landmark prior of the collection (:mod:`lap_model.prior`), or None for a model without it.

    A photo without landmarks (Haar fallback, or none found on a pre-cropped photo) takes the mean face.
    """
    if config.prior != "landmarks":
        return None
    from ..prior import photo_prior, set_prior

    cfg = config.renderer
    return set_prior([photo_prior(p.info.landmarks_crop, p.crop.shape[0], cfg) for p in prepared], cfg)


def prior_inputs(set_prior, device):
    """The collection's landmark prior as the model's tensors (None without a prior)."""
    if set_prior is None:
        return None
    from ..prior import prior_tensors

    return prior_tensors([set_prior], device)


def target_tensor(prepared: PreparedPhoto, device) -> torch.Tensor:
    """(1, 3, R, R) in [-1, 1]."""
    return torch.from_numpy(np.ascontiguousarray(prepared.crop.transpose(2, 0, 1)))[None].to(device) * 2 - 1



def prepare_all(
    sources: list, resolution: int, detect: bool, steps: _Steps, span: float, clock: StageClock
) -> list[PreparedPhoto]:
    """Every photo prepared, ``steps`` told of each over the first ``span`` of the progress.  Photos are
    prepared ``landmarker.GRAPHS`` at a time (the landmarker's graphs run side by side); the first
    photo, in order, that fails raises, as one at a time would, and a cancel stops the ones not begun.
    ``clock`` sums each stage over the photos."""
    if len(sources) == 1:
        steps.report(0.0, "finding the face in photo 1/1")
        return [prepare_photo(sources[0], resolution, detect, clock=clock)]
    clocks = [StageClock() for _ in sources]
    with ThreadPoolExecutor(max_workers=GRAPHS) as pool:
        futures = [pool.submit(prepare_photo, source, resolution, detect, i, clocks[i])
                   for i, source in enumerate(sources)]  # fmt: skip
        try:
            prepared = []
            for i, future in enumerate(futures):
                steps.report(span * i / len(sources), f"finding the face in photo {i + 1}/{len(sources)}")
                prepared.append(future.result())
        finally:
            for future in futures:
                future.cancel()  # those not begun, after a failure or a cancel
            for photo_clock in clocks:
                clock.merge(photo_clock)
    return prepared


def valid_targets(targets: Sequence[int], count: int) -> Sequence[int]:
    """``targets`` when each is an index into a collection of ``count`` photos; else ConfigError."""
    for t in targets:
        if isinstance(t, bool) or not isinstance(t, (int, np.integer)) or not 0 <= t < count:
            raise ConfigError(f"target {t!r} is not a photo index; the collection has {count} photo(s)")
    return targets



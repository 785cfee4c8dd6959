"""The public API: photos of one person in, a :class:`~lap_model.results.Reconstruction` out.

    from lap_model.reconstruct import load_model, reconstruct
    model = load_model()                      # the shipped weights (or load_model("my.safetensors"))
    rec = reconstruct(["a.jpg", "b.jpg"], target=0, resolution=128, model=model)

Every photo of the call is one collection (the same person): the model aggregates them into one
ID-consistent face, then personalises it to the target photo.  ``reconstruct_all`` takes each photo
as the target in turn.  Errors are :mod:`lap_model.errors` types whose message names the file.
"""

from __future__ import annotations

import copy
import dataclasses
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from .config import ModelConfig, from_dict
from .errors import CancelledError, ConfigError, LapError, WeightsError
from .faces import detect_and_crop
from .photos import load_photo
from .phototexture import TextureOptions, texture_fields
from .results import Crop, Light, Reconstruction, View
from .timing import StageClock

ProgressCallback = Callable[[float, str], None]

DEFAULT_REFINE_LR = 1e-4  # the training learning rate: larger steps wreck the prior in a few steps


@dataclass(frozen=True)
class LoadedModel:
    """A ready-to-run model and what identifies it."""

    model: torch.nn.Module  # a LAPModel in eval mode
    config: ModelConfig
    model_id: str
    version: str  # the LAP Face version that wrote the weights, and the first 12 hex of their sha256
    path: str  # the weights file ("" for a model built in memory)


@dataclass(frozen=True)
class PreparedPhoto:
    """One photo loaded, oriented and cropped: what the model sees of it."""

    crop: np.ndarray  # (R, R, 3) float32 in [0, 1] at the reconstruction's resolution
    info: Crop
    image: np.ndarray | None = None  # (H, W, 3) float32, the whole oriented photo (for the texture)


# ---------------------------------------------------------------------------------------------------
# Weights


def _default_weights() -> tuple[dict, object]:
    from .weights import (
        DEFAULT_MODEL_ID,
        DEFAULT_WEIGHTS_PATH,
        REGISTRY_PATH,
        load_model_file,
        load_registered,
    )

    if REGISTRY_PATH.is_file():
        # Checks the whole file against the registry's sha256 (the registry path passed explicitly so
        # that it is read at call time, not bound when lap_model.weights was imported).
        return load_registered(DEFAULT_MODEL_ID, REGISTRY_PATH)
    if DEFAULT_WEIGHTS_PATH.is_file():
        return load_model_file(DEFAULT_WEIGHTS_PATH)
    raise WeightsError(
        f"{DEFAULT_WEIGHTS_PATH}: the shipped weights are not installed; pass a weights file "
        f"(--weights PATH) or train one with lap-train"
    )


def check_device(device: str) -> None:
    """ConfigError unless torch can use ``device`` here (before any weights are read)."""
    try:
        kind = torch.device(device).type
    except (RuntimeError, TypeError) as exc:
        raise ConfigError(f"device {device!r} is not a torch device ({exc})") from None
    if kind == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device {device!r}: no CUDA GPU is available to this torch build; use 'cpu'")
    if kind == "mps" and not torch.backends.mps.is_available():
        raise ConfigError(f"device {device!r}: Apple MPS is not available here; use 'cpu'")


def load_model(path: str | Path | None = None, device: str = "cpu") -> LoadedModel:
    """Load a weights file (default: the shipped model), verified by :mod:`lap_model.weights`.

    Raises :class:`WeightsError` naming the file when it is missing, corrupt, fails its sha256, is of
    another format version, or does not fit the architecture its config describes.
    """
    from .model import LAPModel
    from .weights import DEFAULT_WEIGHTS_PATH, load_model_file

    check_device(device)
    state, meta = load_model_file(path) if path is not None else _default_weights()
    shown = str(path if path is not None else DEFAULT_WEIGHTS_PATH)
    try:
        # weights written before the landmark prior existed are paper-pure LAP models
        stored = {"prior": "none", **meta.config}
        config = from_dict(stored, ModelConfig)
    except ConfigError as exc:
        raise WeightsError(
            f"{shown}: its model config is not one this LAP Face understands ({exc})"
        ) from None
    model = LAPModel(config)
    try:
        model.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()[0]
        raise WeightsError(
            f"{shown}: the tensors do not fit the model its config describes ({first})"
        ) from None
    model.eval().to(device)
    version = f"{meta.package_version}+{meta.file_sha256[:12]}"
    return LoadedModel(model, config, meta.model_id, version, shown)


def wrap_model(model: torch.nn.Module, model_id: str = "in-memory", version: str = "unsaved") -> LoadedModel:
    """A :class:`LoadedModel` around a LAPModel built in memory (training, tests)."""
    return LoadedModel(model.eval(), model.cfg, model_id, version, "")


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


def _as_list(photos) -> list:
    if isinstance(photos, (str, Path, np.ndarray, PreparedPhoto)):
        return [photos]
    photos = list(photos)
    if not photos:
        raise ConfigError("no photos given: a reconstruction needs at least one photo")
    return photos


def _photo_tensor(prepared: Sequence[PreparedPhoto], size: int, device) -> torch.Tensor:
    """(1, N, 3, size, size) in [-1, 1]: every crop resized (area filter) to the networks' input."""
    small = [
        p.crop if p.crop.shape[0] == size else cv2.resize(p.crop, (size, size), interpolation=cv2.INTER_AREA)
        for p in prepared
    ]
    array = np.stack(small).transpose(0, 3, 1, 2)[None]
    return torch.from_numpy(np.ascontiguousarray(array)).to(device) * 2 - 1


def _set_prior(prepared: Sequence[PreparedPhoto], config: ModelConfig):
    """The landmark prior of the collection (:mod:`lap_model.prior`), or None for a model without it.

    A photo without landmarks (Haar fallback, or none found on a pre-cropped photo) takes the mean face.
    """
    if config.prior != "landmarks":
        return None
    from .prior import photo_prior, set_prior

    cfg = config.renderer
    return set_prior([photo_prior(p.info.landmarks_crop, p.crop.shape[0], cfg) for p in prepared], cfg)


def _prior_tensors(set_prior, device):
    if set_prior is None:
        return None
    from .prior import prior_tensors

    return prior_tensors([set_prior], device)


def _target_tensor(prepared: PreparedPhoto, device) -> torch.Tensor:
    """(1, 3, R, R) in [-1, 1]."""
    return torch.from_numpy(np.ascontiguousarray(prepared.crop.transpose(2, 0, 1)))[None].to(device) * 2 - 1


# ---------------------------------------------------------------------------------------------------
# Progress and cancellation


class _Steps:
    """Reports progress through the caller's callback and honours the cancel event between steps."""

    def __init__(self, progress: ProgressCallback | None, cancel: threading.Event | None):
        self.progress, self.cancel = progress, cancel

    def check(self) -> None:
        if self.cancel is not None and self.cancel.is_set():
            raise CancelledError("reconstruction cancelled")

    def report(self, fraction: float, message: str) -> None:
        self.check()
        if self.progress is not None:
            self.progress(float(min(max(fraction, 0.0), 1.0)), message)


# ---------------------------------------------------------------------------------------------------
# Per-subject refinement


def _prior_labels(out, config: ModelConfig, resolution: int):
    """Face labels for unlabelled photos: the canonical face prior seen from each photo's predicted view.

    Returns (regions (B, N, 64, 64) uint8 in {0, 1}, target face (B, R, R) bool); no gradient.
    """
    from .data.face_prior import canonical_face_mask
    from .renderer import warp_canonical

    with torch.no_grad():
        b, n = out.view.shape[:2]
        prior = torch.from_numpy(canonical_face_mask(64).astype(np.float32)).to(out.canon_depth)
        depth = out.canon_depth[:, None].expand(b, n, 64, 64).flatten(0, 1)
        seen, _, _ = warp_canonical(prior.expand(b * n, 1, 64, 64), depth, out.view.flatten(0, 1), config.renderer)  # noqa: E501
        regions = (seen[:, 0] > 0.5).view(b, n, 64, 64).to(torch.uint8)
        prior_r = torch.from_numpy(canonical_face_mask(resolution).astype(np.float32)).to(out.target_depth)
        seen_t, _, _ = warp_canonical(prior_r.expand(b, 1, resolution, resolution), out.target_depth,
                                      out.target_view, config.renderer)
    return regions, seen_t[:, 0] > 0.5


def refine_model(
    loaded: LoadedModel,
    photos: torch.Tensor,
    targets: Sequence[torch.Tensor],
    steps: int,
    resolution: int,
    lr: float = DEFAULT_REFINE_LR,
    steps_report: _Steps | None = None,
    span: tuple[float, float] = (0.0, 1.0),
    prior=None,
) -> LoadedModel:
    """A copy of the model fine-tuned on these photos for ``steps`` Adam steps of training's joint-stage
    objective (:mod:`lap_model.training.objective`), the face labels taken from the face prior.

    Step k takes photo k mod N as the target, so every photo is personalised against.  The
    original model is left untouched.
    """
    from .training.objective import stage_forward, stage_objective

    model = copy.deepcopy(loaded.model).train()
    optimiser = torch.optim.Adam(model.parameters(), lr=lr)
    count = photos.shape[1]
    set_mask = torch.ones(photos.shape[:2], dtype=torch.bool, device=photos.device)
    for step in range(steps):
        if steps_report is not None:
            fraction = span[0] + (span[1] - span[0]) * step / steps
            steps_report.report(fraction, f"refining on the photos: step {step + 1}/{steps}")
        index = step % count
        batch = {"photos": photos, "set_mask": set_mask, "target": targets[index], "prior": prior}
        out = stage_forward(model, batch, "joint", resolution, target_index=index)
        batch["regions"], batch["target_face"] = _prior_labels(out, loaded.config, resolution)
        loss, _ = stage_objective(out, batch, "joint", loaded.config)
        if not torch.isfinite(loss):
            raise LapError(f"per-subject refinement diverged at step {step + 1} (loss {float(loss)})")
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
    model.eval()
    return LoadedModel(model, loaded.config, loaded.model_id, f"{loaded.version}+refined{steps}", loaded.path)


# ---------------------------------------------------------------------------------------------------
# Output conversion


def _image(tensor: torch.Tensor) -> np.ndarray:
    """(3, H, W) in [-1, 1] -> (H, W, 3) float32 in [0, 1]."""
    return np.ascontiguousarray(
        (tensor.detach().float().clamp(-1, 1) / 2 + 0.5).permute(1, 2, 0).cpu().numpy()
    )


def _numpy(tensor: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(tensor.detach().float().cpu().numpy())


def _light(raw: torch.Tensor, config: ModelConfig) -> Light:
    from .renderer import light_from_raw

    ambient, diffuse, direction = light_from_raw(raw[None].float(), config.renderer)
    return Light(float(ambient[0, 0]), float(diffuse[0, 0]), tuple(float(v) for v in direction[0]))


def _view(raw: torch.Tensor, config: ModelConfig) -> View:
    r = config.renderer
    raw = raw.detach().float().cpu()
    rotation = tuple(float(v) * r.xyz_rotation_range_deg for v in raw[:3])
    translation = (
        float(raw[3]) * r.xy_translation_range,
        float(raw[4]) * r.xy_translation_range,
        float(raw[5]) * r.z_translation_range,
    )
    return View(rotation, translation)


def _face_masks(out, resolution: int, config: ModelConfig) -> tuple[np.ndarray, np.ndarray]:
    """The canonical face prior at R, and the same region seen from the target's predicted view."""
    from .data.face_prior import canonical_face_mask
    from .renderer import warp_canonical

    canonical = canonical_face_mask(resolution)
    prior = torch.from_numpy(canonical.astype(np.float32))[None, None].to(out.target_depth)
    with torch.no_grad():
        warped, _, _ = warp_canonical(prior, out.target_depth[:1], out.target_view[:1], config.renderer)
    return canonical.copy(), _numpy(warped[0, 0]) > 0.5


def _to_reconstruction(
    out, prepared: Sequence[PreparedPhoto], target: int, resolution: int, loaded: LoadedModel,
    texture: TextureOptions | None = None,
) -> Reconstruction:
    mask = _numpy(out.target_mask[0]).astype(bool)
    face_mask, face_view = _face_masks(out, resolution, loaded.config)
    face_view &= mask
    depth_view = _numpy(out.target_view_depth[0])
    depth_view[~face_view] = np.nan
    crops = tuple(p.info for p in prepared)
    warnings = tuple(w for c in crops for w in c.warnings)
    albedo = _image(out.target_albedo[0])
    textured = texture_fields(out, prepared, target, loaded.config.renderer, albedo, face_mask, texture)
    return Reconstruction(
        resolution=resolution,
        canonical_depth=_numpy(out.canon_depth[0]),
        canonical_albedo=_image(out.canon_albedo[0]),
        depth=_numpy(out.target_depth[0]),
        albedo=albedo,
        normal=_numpy(out.target_normal[0]),
        confidence=_numpy(out.target_conf[0, 0]),
        light=_light(out.target_light[0], loaded.config),
        view=_view(out.target_view[0], loaded.config),
        depth_view=depth_view.astype(np.float32),
        mask_view=mask,
        rerender=_image(out.target_recon[0]),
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
        views=tuple(_view(out.view[0, i], loaded.config) for i in range(len(prepared))),
        lights=tuple(_light(out.light[0, i], loaded.config) for i in range(len(prepared))),
    )


def _with_prior(rec: Reconstruction, landmark_prior) -> Reconstruction:
    """The landmark prior the model stood on, for showing beside its result (None without one)."""
    if landmark_prior is None:
        return rec
    return dataclasses.replace(
        rec,
        prior_depth=landmark_prior.depth.copy(),
        prior_mask=landmark_prior.mask.copy(),
        prior_found=landmark_prior.found.copy(),
    )


# ---------------------------------------------------------------------------------------------------
# Public entry points


def _check_resolution(loaded: LoadedModel, resolution: int) -> None:
    sizes = loaded.config.network.target_sizes
    if resolution not in sizes:
        raise ConfigError(
            f"resolution {resolution} is not supported by this model; choose from {sorted(sizes)}"
        )


def _prepare_all(
    sources: list, resolution: int, detect: bool, steps: _Steps, span: float, clock: StageClock
) -> list[PreparedPhoto]:
    prepared = []
    for i, source in enumerate(sources):
        steps.report(span * i / len(sources), f"finding the face in photo {i + 1}/{len(sources)}")
        prepared.append(prepare_photo(source, resolution, detect, index=i, clock=clock))
    return prepared


def _valid(targets: Sequence[int], count: int) -> Sequence[int]:
    """``targets`` when each is an index into a collection of ``count`` photos; else ConfigError."""
    for t in targets:
        if isinstance(t, bool) or not isinstance(t, (int, np.integer)) or not 0 <= t < count:
            raise ConfigError(f"target {t!r} is not a photo index; the collection has {count} photo(s)")
    return targets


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
    timings: dict[str, float] | None = None,
) -> list[Reconstruction]:
    """One :class:`Reconstruction` per photo of the collection, each photo the target in turn
    (or only those in ``targets``).  Photos are loaded, cropped (and the model refined) once.

    ``texture``: "photos" (default; the albedo texture projected from the photos, see
    :mod:`lap_model.phototexture`) or "model" (the network's albedo); ``texture_size``: its side (16 to
    2048); ``texture_exclude``: photo indices left out of the texture (the held-out-photo check).
    ``timings`` gets the seconds of each stage as it ends ("load model" (about 0 when a model is
    given), "load photos", "detect", "model"); every result carries them as ``timings``."""
    steps = _Steps(progress, cancel)
    steps.check()
    clock = StageClock(timings)
    with clock.stage("load model"):
        loaded = model if model is not None else load_model(device=device)
    loaded.model.to(device)
    _check_resolution(loaded, resolution)
    if refine_steps < 0:
        raise ConfigError(f"refine_steps must be >= 0, not {refine_steps}")
    sources = _as_list(photos)
    options = TextureOptions.checked(texture, texture_size, texture_exclude, len(sources))
    targets = (
        list(range(len(sources))) if targets is None else [int(t) for t in _valid(targets, len(sources))]
    )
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
        out = _predict(loaded, photo_tensor, t, resolution, prior)
        rec = _to_reconstruction(out, prepared, t, resolution, loaded, options)
        results.append(_with_prior(rec, landmark_prior))
    steps.report(1.0, "done")
    clock.add("model", started)
    return [dataclasses.replace(rec, timings=dict(clock.seconds)) for rec in results]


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
    timings: dict[str, float] | None = None,
) -> Reconstruction:
    """Reconstruct the face of photo ``target`` of a collection of photos of one person (N >= 1).

    ``photos``: one path or (H, W, 3) array, or a list of them.  ``progress(fraction, message)`` is
    called between steps; setting ``cancel`` stops at the next step with :class:`CancelledError`.
    """
    return reconstruct_all(
        photos, resolution, detect, refine_steps, model, device, progress, cancel, [target], refine_lr,
        texture=texture, texture_size=texture_size, texture_exclude=texture_exclude, timings=timings,
    )[0]

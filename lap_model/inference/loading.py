"""Loading a model: the shipped weights (checked against the registry), a file, or one built in memory."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from ..config import ModelConfig, model_config_from_stored
from ..errors import ConfigError, WeightsError


@dataclass(frozen=True)
class LoadedModel:
    """A ready-to-run model and what identifies it."""

    model: torch.nn.Module  # a LAPModel in eval mode
    config: ModelConfig
    model_id: str
    version: str  # the LAP Face version that wrote the weights, and the first 12 hex of their sha256
    path: str  # the weights file ("" for a model built in memory)



# ---------------------------------------------------------------------------------------------------
# Weights


def _default_weights() -> tuple[dict, object]:
    from ..weights import (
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
    from ..model import LAPModel
    from ..weights import DEFAULT_WEIGHTS_PATH, load_model_file

    check_device(device)
    state, meta = load_model_file(path) if path is not None else _default_weights()
    shown = str(path if path is not None else DEFAULT_WEIGHTS_PATH)
    try:
        config = model_config_from_stored(meta.config)  # older files: the architecture they had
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
    # Channels-last convolutions run the forward about 40 % faster on a CPU (oneDNN's native layout),
    # the same numbers to float rounding (tests/model/test_weights.py).
    model.eval().to(device, memory_format=torch.channels_last)
    version = f"{meta.package_version}+{meta.file_sha256[:12]}"
    return LoadedModel(model, config, meta.model_id, version, shown)


def wrap_model(model: torch.nn.Module, model_id: str = "in-memory", version: str = "unsaved") -> LoadedModel:
    """A :class:`LoadedModel` around a LAPModel built in memory (training, tests)."""
    return LoadedModel(model.eval(), model.cfg, model_id, version, "")



"""Saving, loading and registering LAP Face weights.

Weights are safetensors files only: nothing here ever unpickles a file (no ``torch.load``), so a
file from an untrusted source can at worst be refused.  Every file carries, in its safetensors
metadata (string to string, as the format requires):

* ``format_version``: the layout of this metadata (:data:`FORMAT_VERSION`);
* ``package_version``: the LAP Face version that wrote it;
* ``model_id``, ``created`` (UTC, ISO 8601);
* ``config`` and ``recipe``: JSON (the model config and how the weights were made);
* ``tensors_sha256``: a sha256 over the tensors themselves (see :func:`tensors_sha256`), so that a
  file can be checked without any registry.

The registry (``weights/registry.json``) maps a model id to ``{"file", "sha256", "description"}``,
where ``sha256`` is the digest of the whole file and ``file`` is relative to the registry's folder
(or absolute for a file elsewhere).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import save_file

import lap_model

from .errors import WeightsError
from .safetensors_file import FIX_HINT, check_header, file_sha256, read_safetensors, tensors_sha256

FORMAT_VERSION = 1
WEIGHTS_DIR = Path(lap_model.__file__).parent / "weights"
DEFAULT_WEIGHTS_PATH = WEIGHTS_DIR / "lap_default.safetensors"
REGISTRY_PATH = WEIGHTS_DIR / "registry.json"
DEFAULT_MODEL_ID = "lap-default"

_REQUIRED_META = ("format_version", "package_version", "model_id", "config", "recipe", "tensors_sha256")


@dataclass(frozen=True)
class WeightsMeta:
    """What a weights file says about itself (its safetensors metadata, decoded)."""

    format_version: int
    package_version: str  # the LAP Face version that wrote the file
    model_id: str
    config: dict[str, Any]
    recipe: dict[str, Any]
    created: str  # UTC, ISO 8601
    tensors_sha256: str  # stamp over the tensors, checked on load
    file_sha256: str  # digest of the whole file as read


@dataclass(frozen=True)
class RegistryEntry:
    """One model of the registry."""

    model_id: str
    file: str  # as written in registry.json
    path: Path  # ``file`` resolved against the registry's folder
    sha256: str  # of the whole file
    description: str


# ---------------------------------------------------------------------------------------------------
# Saving


def _json_text(path: Path, what: str, value: dict | None) -> str:
    """``value`` as sorted JSON, or a WeightsError naming the file when it is not JSON-serialisable."""
    if value is None:
        value = {}
    if not isinstance(value, Mapping):
        raise WeightsError(f"{path}: cannot write weights: {what} must be a dict, not {type(value).__name__}")
    try:
        return json.dumps(dict(value), sort_keys=True)
    except (TypeError, ValueError) as e:
        raise WeightsError(f"{path}: cannot write weights: {what} is not JSON-serialisable ({e})") from e


def _prepare_tensors(path: Path, state_dict: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Contiguous CPU copies-if-needed of the tensors; tensors sharing storage are cloned (safetensors
    refuses shared memory)."""
    if not state_dict:
        raise WeightsError(f"{path}: cannot write weights: the state dict is empty")
    out: dict[str, torch.Tensor] = {}
    seen: set[int] = set()
    for name, t in state_dict.items():
        if not isinstance(name, str) or not isinstance(t, torch.Tensor):
            raise WeightsError(f"{path}: cannot write weights: entry {name!r} is not a str -> Tensor pair")
        t = t.detach().to("cpu").contiguous()
        ptr = t.untyped_storage().data_ptr()
        if t.numel() and ptr in seen:
            t = t.clone()
        seen.add(t.untyped_storage().data_ptr())
        out[name] = t
    return out


def _metadata(path: Path, tensors, config, recipe, model_id: str) -> dict[str, str]:
    """The string-to-string metadata stamped into a weights file."""
    return {
        "format_version": str(FORMAT_VERSION),
        "package_version": lap_model.__version__,
        "model_id": str(model_id),
        "config": _json_text(path, "config", config),
        "recipe": _json_text(path, "recipe", recipe),
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "tensors_sha256": tensors_sha256(tensors),
    }


def save_model_file(
    path: str | os.PathLike,
    state_dict: Mapping[str, torch.Tensor],
    config: dict,
    recipe: dict | None = None,
    model_id: str = DEFAULT_MODEL_ID,
    overwrite: bool = False,
) -> str:
    """Write ``state_dict`` to ``path`` as a stamped safetensors file; returns the file's sha256.

    The file is written to a temporary file in the same folder, then moved into place with
    ``os.replace``, so a reader never sees half a file.  An existing file is refused unless
    ``overwrite=True``.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise WeightsError(f"{path}: a file is already there; pass overwrite=True to replace it")
    tensors = _prepare_tensors(path, state_dict)
    meta = _metadata(path, tensors, config, recipe, model_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        save_file(tensors, str(tmp), metadata=meta)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        digest = file_sha256(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return digest


# ---------------------------------------------------------------------------------------------------
# Loading


def _parse_format_version(path: Path, meta: dict[str, str]) -> int:
    """The file's format version, or a WeightsError when it is missing or not the one read here."""
    if "format_version" not in meta:
        raise WeightsError(
            f"{path}: no format_version in its metadata, so it is not a LAP Face weights file; "
            f"export it with lap_model.weights.save_model_file"
        )
    try:
        version = int(meta["format_version"])
    except ValueError:
        raise WeightsError(
            f"{path}: format_version {meta['format_version']!r} is not an integer; {FIX_HINT}"
        ) from None
    if version != FORMAT_VERSION:
        raise WeightsError(
            f"{path}: weights format_version {version}, but LAP Face {lap_model.__version__} reads format "
            f"{FORMAT_VERSION}; install a LAP Face release that matches the file, or re-export the weights"
        )
    return version


def _parse_json(path: Path, meta: dict[str, str], key: str) -> dict[str, Any]:
    """One JSON field of the metadata, decoded to a dict."""
    try:
        value = json.loads(meta[key])
    except ValueError as e:
        raise WeightsError(f"{path}: its metadata field {key!r} is not valid JSON ({e}); {FIX_HINT}") from e
    if not isinstance(value, dict):
        raise WeightsError(f"{path}: its metadata field {key!r} is not a JSON object; {FIX_HINT}")
    return value


def load_model_file(
    path: str | os.PathLike, expected_sha256: str | None = None
) -> tuple[dict[str, torch.Tensor], WeightsMeta]:
    """Read and verify a weights file written by :func:`save_model_file`.

    Returns ``(state_dict, meta)`` with CPU tensors.  Raises :class:`WeightsError`, naming the file,
    when it is missing, not a safetensors file, corrupt or truncated, of another format version,
    when its tensors do not match their ``tensors_sha256`` stamp, or when ``expected_sha256`` is given
    and the whole file's sha256 differs.
    """
    path = Path(path)
    if not path.is_file():
        raise WeightsError(
            f"{path}: weights file not found; check the path, or train and export weights with lap-train"
        )
    check_header(path)
    digest = file_sha256(path)
    if expected_sha256 is not None and digest != expected_sha256.lower():
        raise WeightsError(
            f"{path}: sha256 is {digest}, expected {expected_sha256}; the file is not the one registered "
            f"(damaged, replaced or a different release); {FIX_HINT}"
        )
    tensors, meta = read_safetensors(path)
    version = _parse_format_version(path, meta)
    missing = [k for k in _REQUIRED_META if k not in meta]
    if missing:
        raise WeightsError(f"{path}: metadata lacks {', '.join(missing)}; {FIX_HINT}")
    actual = tensors_sha256(tensors)
    if actual != meta["tensors_sha256"]:
        raise WeightsError(
            f"{path}: its tensors do not match their tensors_sha256 stamp ({actual} != "
            f"{meta['tensors_sha256']}); the file was altered or damaged; {FIX_HINT}"
        )
    return tensors, WeightsMeta(
        format_version=version,
        package_version=meta["package_version"],
        model_id=meta["model_id"],
        config=_parse_json(path, meta, "config"),
        recipe=_parse_json(path, meta, "recipe"),
        created=meta.get("created", ""),
        tensors_sha256=actual,
        file_sha256=digest,
    )


# ---------------------------------------------------------------------------------------------------
# Registry


def _read_registry(registry_path: Path, must_exist: bool) -> dict[str, dict[str, str]]:
    """The registry's mapping ``model_id -> {file, sha256, description}`` ({} if absent and allowed)."""
    if not registry_path.is_file():
        if must_exist:
            raise WeightsError(
                f"{registry_path}: weights registry not found; register a model with "
                f"lap_model.weights.register_model"
            )
        return {}
    try:
        data = json.loads(registry_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise WeightsError(
            f"{registry_path}: the weights registry is not valid JSON ({e}); fix or delete it, "
            f"then register the models again"
        ) from e
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise WeightsError(
            f"{registry_path}: the weights registry must map model ids to objects "
            f"{{file, sha256, description}}; fix or delete it"
        )
    return data


def _write_registry(registry_path: Path, data: dict[str, dict[str, str]]) -> None:
    """Write the registry atomically (tmp file + os.replace)."""
    registry_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = registry_path.with_name(f".{registry_path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        os.replace(tmp, registry_path)
    finally:
        if tmp.exists():
            tmp.unlink()


def _registry_file_name(registry_path: Path, path: Path) -> str:
    """``path`` relative to the registry's folder when it lies inside it, else absolute (posix form)."""
    path = path.resolve()
    try:
        return path.relative_to(registry_path.parent.resolve()).as_posix()
    except ValueError:
        return path.as_posix()


def register_model(
    model_id: str, path: str | os.PathLike, description: str, registry_path: str | os.PathLike = REGISTRY_PATH
) -> RegistryEntry:
    """Verify the weights file at ``path`` and record it in the registry under ``model_id``.

    The file must load (see :func:`load_model_file`) and be stamped with the same ``model_id``.
    An existing entry of that id is replaced.
    """
    path, registry_path = Path(path), Path(registry_path)
    _, meta = load_model_file(path)
    if meta.model_id != model_id:
        raise WeightsError(
            f"{path}: the file is stamped model_id {meta.model_id!r}, not {model_id!r}; "
            f"register it under its own id or re-export it"
        )
    data = _read_registry(registry_path, must_exist=False)
    file_name = _registry_file_name(registry_path, path)
    data[model_id] = {"file": file_name, "sha256": meta.file_sha256, "description": str(description)}
    _write_registry(registry_path, data)
    return registry_entry(model_id, registry_path)


def registered_ids(registry_path: str | os.PathLike = REGISTRY_PATH) -> list[str]:
    """The model ids in the registry (none if it does not exist)."""
    return sorted(_read_registry(Path(registry_path), must_exist=False))


def registry_entry(model_id: str, registry_path: str | os.PathLike = REGISTRY_PATH) -> RegistryEntry:
    """The registry's entry for ``model_id``; WeightsError if the registry or the id is missing."""
    registry_path = Path(registry_path)
    data = _read_registry(registry_path, must_exist=True)
    if model_id not in data:
        known = ", ".join(sorted(data)) or "none"
        raise WeightsError(f"{registry_path}: no model {model_id!r} in the weights registry (known: {known})")
    e = data[model_id]
    missing = ", ".join(k for k in ("file", "sha256", "description") if k not in e)
    if missing:
        raise WeightsError(f"{registry_path}: entry {model_id!r} lacks {missing}; register it again")
    file_path = registry_path.parent / e["file"]  # an absolute ``file`` stays as it is
    return RegistryEntry(model_id, e["file"], file_path, e["sha256"], e["description"])


def load_registered(
    model_id: str, registry_path: str | os.PathLike = REGISTRY_PATH
) -> tuple[dict[str, torch.Tensor], WeightsMeta]:
    """Load a registered model, checking the whole file against the registry's sha256."""
    entry = registry_entry(model_id, registry_path)
    return load_model_file(entry.path, expected_sha256=entry.sha256)

"""The safetensors container of a weights file, read defensively, and its digests.

:func:`check_header` refuses a file that cannot be safetensors (a pickle renamed, a truncated or
oversized header) before the parser sees it; :func:`read_safetensors` reads tensors and metadata
without unpickling anything; :func:`tensors_sha256` stamps the tensors, :func:`file_sha256` the file.
:mod:`lap_model.weights` builds the stamped weights files and the registry on them.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
from collections.abc import Mapping
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open

from .errors import WeightsError

HEADER_LIMIT = 100 * 1024 * 1024  # safetensors' own limit on the JSON header
FIX_HINT = "re-download it, re-export it with lap_model.weights.save_model_file, or retrain"


def tensors_sha256(state_dict: Mapping[str, torch.Tensor]) -> str:
    """sha256 over tensors: for each key in sorted order, its name, dtype, shape and raw bytes.

    Each field is length-prefixed so that no two different state dicts give the same byte stream.
    Tensors may live on any device and have any layout; their values are what is hashed.
    """
    h = hashlib.sha256()
    for name in sorted(state_dict):
        t = state_dict[name].detach().to("cpu").contiguous()
        raw = t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b""
        for field in (name.encode("utf-8"), str(t.dtype).encode(), json.dumps(list(t.shape)).encode(), raw):
            h.update(struct.pack("<Q", len(field)))
            h.update(field)
    return h.hexdigest()


def file_sha256(path: str | os.PathLike) -> str:
    """sha256 of a whole file (read in chunks by ``hashlib.file_digest``)."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def check_header(path: Path) -> None:
    """Refuse a file that cannot be a safetensors file, before the parser sees it.

    A safetensors file starts with a little-endian u64 ``n``, then ``n`` bytes of JSON (an object).
    """
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(8)
        if len(head) < 8:
            raise WeightsError(
                f"{path}: not a safetensors file ({size} bytes, shorter than its header); {FIX_HINT}"
            )
        (n,) = struct.unpack("<Q", head)
        if n == 0 or n > HEADER_LIMIT or n > size - 8:
            raise WeightsError(
                f"{path}: not a safetensors file (header length {n} does not fit a {size}-byte file); "
                f"LAP Face reads only .safetensors weights, never pickles; {FIX_HINT}"
            )
        raw = f.read(n)
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise WeightsError(
            f"{path}: not a safetensors file (its header is not JSON: {e}); {FIX_HINT}"
        ) from e
    if not isinstance(header, dict):
        raise WeightsError(f"{path}: not a safetensors file (its header is not a JSON object); {FIX_HINT}")


def read_safetensors(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """Tensors and metadata through ``safetensors.safe_open`` (no pickle anywhere)."""
    try:
        with safe_open(str(path), framework="pt", device="cpu") as f:
            meta = dict(f.metadata() or {})
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except (SafetensorError, OSError, ValueError, RuntimeError) as e:
        raise WeightsError(f"{path}: corrupt or truncated safetensors file ({e}); {FIX_HINT}") from e
    return tensors, meta

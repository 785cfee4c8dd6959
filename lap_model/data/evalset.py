"""The evaluation-set format, a writer of synthetic held-out sets, and a reader.

Layout (docs/data.md)::

    <root>/<set>/<identity>/<name>.png         the photo, 8-bit RGB, square
    <root>/<set>/<identity>/<name>.depth.npy   float32 (S, S), depth along the camera axis in this
                                               photo's own view, NaN outside the face
    <root>/<set>/<identity>/<name>.mask.png    optional, 8-bit, 255 = face (else ~isnan(depth))
    <root>/<set>/manifest.json                 optional: how the set was made, per-photo metadata

The camera is the model's (``lap_model.results``: pinhole, fov 10 deg, pixel centres).  Any source
of ground truth can be brought into this form (a scanner, Unsup3D's BFM test set converted to
NaN-outside depth, ...); :func:`write_synthetic_evalset` makes one from held-out synthetic identities.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from ..errors import LapError

DEPTH_SUFFIX = ".depth.npy"
MASK_SUFFIX = ".mask.png"
EVAL_PHOTO_SEED = 0xE7A15E7  # photo ids of eval sets come from this seed, never used by training draws


@dataclass(frozen=True)
class EvalPhoto:
    """One evaluation photo; unpacks as ``identity, name, image, depth``."""

    identity: str  # the identity folder, relative to the path given to read_evalset
    name: str
    image: np.ndarray  # (S, S, 3) float32 in [0, 1]
    depth: np.ndarray  # (S, S) float32, NaN outside the face
    mask: np.ndarray  # (S, S) bool: the mask file if there is one, else ~isnan(depth)
    path: Path

    def __iter__(self):
        return iter((self.identity, self.name, self.image, self.depth))


# ---------------------------------------------------------------------------------------------
# Writing


def write_photo(
    folder: Path, name: str, image: np.ndarray, depth: np.ndarray, mask: np.ndarray | None = None
) -> None:
    """Write one photo of the format: ``image`` (S, S, 3) in [0, 1], ``depth`` (S, S) NaN outside the face."""
    image = np.asarray(image)
    depth = np.asarray(depth, np.float32)
    if (
        image.ndim != 3
        or image.shape[2] != 3
        or image.shape[:2] != depth.shape
        or depth.shape[0] != depth.shape[1]
    ):
        raise LapError(
            f"{folder / name}: need a square (S, S, 3) image and an (S, S) depth, "
            f"got {image.shape} and {depth.shape}"
        )
    folder.mkdir(parents=True, exist_ok=True)
    pixels = np.clip(np.round(np.asarray(image, np.float64) * 255), 0, 255).astype(np.uint8)
    Image.fromarray(pixels).save(folder / f"{name}.png")
    np.save(folder / f"{name}{DEPTH_SUFFIX}", depth)
    if mask is not None:
        Image.fromarray(np.asarray(mask, bool).astype(np.uint8) * 255).save(folder / f"{name}{MASK_SUFFIX}")


def write_synthetic_evalset(root, set_name: str, faces, identities: int = 20, photos_per_identity: int = 6,
                            difficulty: float = 0.5, first: int = 0) -> Path:  # fmt: skip
    """Render held-out identities ``first .. first + identities - 1`` into ``root/set_name``.

    Identities come from the held-out range (``faces.heldout_index``), which training never draws;
    photo ids from :data:`EVAL_PHOTO_SEED`.  Returns the set folder.
    """
    set_dir = Path(root) / set_name
    records = []
    for k in range(first, first + identities):
        index = faces.heldout_index(k)
        collection = faces.render_collection(index, photos_per_identity, difficulty, EVAL_PHOTO_SEED)
        folder = set_dir / f"id{index:09d}"
        for j in range(len(collection)):
            name = f"{j:02d}"
            write_photo(folder, name, collection.images[j], collection.depth_view[j], collection.mask[j])
            records.append({
                "identity": folder.name,
                "name": name,
                "photo_id": int(collection.photo_ids[j]),
                "pose_deg": collection.poses[j].round(4).tolist(),
                "translation": collection.translations[j].round(6).tolist(),
                "light_ambient": round(float(collection.lights["ambient"][j]), 4),
                "light_diffuse": round(float(collection.lights["diffuse"][j]), 4),
                "light_direction": collection.lights["direction"][j].round(5).tolist(),
            })  # fmt: skip
    manifest = {
        "generator": f"{type(faces).__module__}.{type(faces).__qualname__}",
        "seed": faces.seed,
        "image_size": faces.size,
        "difficulty": difficulty,
        "heldout_indices": [faces.heldout_index(first), faces.heldout_index(first + identities - 1)],
        "photos": records,
    }
    (set_dir / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return set_dir


# ---------------------------------------------------------------------------------------------
# Reading


def read_evalset(path) -> Iterator[EvalPhoto]:
    """Every photo under ``path`` (one set, or a folder of sets), sorted by identity then name.

    Raises :class:`LapError` naming the file for a photo without its depth, an unreadable file, or
    a depth whose shape does not match the photo.
    """
    root = Path(path)
    if not root.is_dir():
        raise LapError(f"{root}: not a folder (expected <set>/<identity>/<name>.png and .depth.npy files)")
    for png in sorted(p for p in root.rglob("*.png") if not p.name.endswith(MASK_SUFFIX)):
        yield _read_photo(root, png)


def _read_photo(root: Path, png: Path) -> EvalPhoto:
    name = png.name[: -len(".png")]
    depth_path = png.with_name(name + DEPTH_SUFFIX)
    if not depth_path.exists():
        raise LapError(f"{png}: no depth file {depth_path.name} beside it")
    image = _read_image(png)
    try:
        depth = np.load(depth_path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise LapError(f"{depth_path}: not a readable .npy depth map ({exc})") from None
    if depth.ndim != 2 or depth.shape != image.shape[:2]:
        raise LapError(
            f"{depth_path}: depth of shape {depth.shape} does not match the photo {image.shape[:2]}"
        )
    mask_path = png.with_name(name + MASK_SUFFIX)
    if mask_path.exists():
        mask = _read_mask(mask_path, depth.shape)
    else:
        mask = np.isfinite(depth)
    identity = png.parent.relative_to(root).as_posix() if png.parent != root else root.name
    return EvalPhoto(identity, name, image, depth.astype(np.float32), mask, png)


def _read_image(path: Path) -> np.ndarray:
    try:
        with Image.open(path) as img:
            rgb = np.asarray(img.convert("RGB"), np.float32) / 255
    except (OSError, UnidentifiedImageError) as exc:
        raise LapError(f"{path}: not a readable image ({exc})") from None
    return rgb


def _read_mask(path: Path, shape) -> np.ndarray:
    try:
        with Image.open(path) as img:
            mask = np.asarray(img.convert("L")) > 127
    except (OSError, UnidentifiedImageError) as exc:
        raise LapError(f"{path}: not a readable mask image ({exc})") from None
    if mask.shape != tuple(shape):
        raise LapError(f"{path}: mask of shape {mask.shape} does not match the photo {tuple(shape)}")
    return mask


def group_by_identity(samples) -> dict[str, list]:
    """{identity: its samples, in order} of an evaluation set's samples."""
    groups: dict[str, list] = {}
    for s in samples:
        groups.setdefault(s.identity, []).append(s)
    return groups

"""Real photo collections: one folder per identity (CelebA or CASIA-WebFace sorted by identity).

::

    <root>/<identity>/<any name>.jpg|.jpeg|.png|.bmp|.webp

Each photo is loaded (``lap_model.photos.load_photo``) and cropped exactly as the inference path
crops it (``lap_model.faces.detect_and_crop``), then parsed into the region labels of the relaxed
consistency loss (0 background, 1 skin, 2 eyes, 3 brows, 4 mouth).  Following the paper (sec. 3.1):

* identities with fewer than ``min_photos`` usable photos (default 6) are dropped;
* hard samples are dropped: a photo whose parsed face covers less than ``min_face_fraction`` of the
  crop (large occlusion, extreme light, a failed parse: "a corrupt facial region much smaller than
  background");
* unreadable and faceless photos are skipped and counted (:class:`LoadReport`), never fatal.

Parsers (``parser=``; :mod:`region_parsing`):

* ``"mediapipe"``: MediaPipe FaceMesh's 468 landmarks (mediapipe 0.10.21, which bundles the model;
  install with ``pip install --no-deps mediapipe==0.10.21 "protobuf>=4.25.3,<5" absl-py
  flatbuffers attrs`` so numpy and opencv stay as they are).  Polygons of the face oval, eyes,
  brows and lips are filled from the landmarks.
* ``"haar"``: the fallback needing nothing beyond OpenCV.  The synthetic template's region
  polygons in the canonical framing (which the crop reproduces) are aligned on OpenCV's Haar eye
  detections when both eyes are found, and skin is the face oval gated by a skin-colour model
  estimated from the cheeks and nose of that photo.
* ``"auto"`` (default): mediapipe when it imports, else haar.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ..errors import LapError, NoFaceError, PhotoError
from .region_parsing import make_parser

PHOTO_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".webp")
PARSE_SIZE = 256  # landmarks and Haar eyes are found on a crop this large, then scaled down
MIN_FACE_FRACTION = 0.2


@dataclass
class RealCollection:
    identity: str
    paths: list[Path]
    images: np.ndarray  # (N, S, S, 3) float32 in [0, 1]
    regions: np.ndarray  # (N, S, S) uint8
    crops: list  # lap_model.results.Crop per photo (crop_to_original at size S)

    def __len__(self) -> int:
        return len(self.paths)


@dataclass
class LoadReport:
    identities_found: int = 0
    identities_kept: int = 0
    dropped_identities: list[str] = field(default_factory=list)  # fewer than min_photos usable photos
    photos_found: int = 0
    photos_used: int = 0  # photos in the kept collections
    skipped: list[tuple[str, str, str]] = field(default_factory=list)  # (path, reason, message)

    def count(self, reason: str) -> int:
        """Skipped photos for ``reason``: "unreadable", "no_face" or "hard_sample"."""
        return sum(1 for _, r, _ in self.skipped if r == reason)

    def merge(self, other: LoadReport) -> None:
        self.identities_found += other.identities_found
        self.identities_kept += other.identities_kept
        self.dropped_identities += other.dropped_identities
        self.photos_found += other.photos_found
        self.photos_used += other.photos_used
        self.skipped += other.skipped


class RealCollections:
    """Identities (folders) of real photos, cropped and parsed like the inference path sees them."""

    def __init__(self, root, image_size: int = 64, min_photos: int = 6, parser: str = "auto",
                 min_face_fraction: float = MIN_FACE_FRACTION):  # fmt: skip
        self.root = Path(root)
        if not self.root.is_dir():
            raise LapError(f"{self.root}: not a folder of identity folders")
        if min_photos < 1:
            raise LapError(f"min_photos must be >= 1, got {min_photos}")
        self.size = int(image_size)
        self.min_photos = int(min_photos)
        self.min_face_fraction = float(min_face_fraction)
        self.parser = make_parser(parser)

    def identities(self) -> dict[str, list[Path]]:
        """identity -> photo files, for folders with at least ``min_photos`` files (nothing decoded)."""
        out = {}
        for folder in sorted(p for p in self.root.iterdir() if p.is_dir()):
            files = sorted(
                f for f in folder.iterdir() if f.is_file() and f.suffix.lower() in PHOTO_EXTENSIONS
            )
            if len(files) >= self.min_photos:
                out[folder.name] = files
        return out

    def load(
        self, identity: str, paths: Iterable[Path] | None = None
    ) -> tuple[RealCollection | None, LoadReport]:
        """Crop and parse one identity's photos.  None (and the identity reported dropped) when fewer
        than ``min_photos`` survive."""
        paths = list(paths) if paths is not None else self._files(identity)
        report = LoadReport(identities_found=1, photos_found=len(paths))
        kept_paths, images, regions, crops = [], [], [], []
        for path in paths:
            result = self._load_photo(path, report)
            if result is None:
                continue
            image, region, crop = result
            kept_paths.append(path)
            images.append(image)
            regions.append(region)
            crops.append(crop)
        if len(kept_paths) < self.min_photos:
            report.dropped_identities.append(identity)
            return None, report
        report.photos_used = len(kept_paths)
        report.identities_kept = 1
        return RealCollection(identity, kept_paths, np.stack(images), np.stack(regions), crops), report

    def load_all(self) -> tuple[list[RealCollection], LoadReport]:
        """Every identity folder under ``root``: the kept collections and one report for all of them."""
        report = LoadReport()
        kept = []
        folders = sorted(p for p in self.root.iterdir() if p.is_dir())
        listed = self.identities()
        for folder in folders:
            if folder.name not in listed:
                report.identities_found += 1
                report.photos_found += len(self._files(folder.name))
                report.dropped_identities.append(folder.name)
                continue
            collection, one = self.load(folder.name, listed[folder.name])
            report.merge(one)
            if collection is not None:
                kept.append(collection)
        return kept, report

    def _files(self, identity: str) -> list[Path]:
        folder = self.root / identity
        return sorted(f for f in folder.iterdir() if f.is_file() and f.suffix.lower() in PHOTO_EXTENSIONS)

    def _load_photo(self, path: Path, report: LoadReport):
        from ..faces import crop_matrix, detect_and_crop
        from ..photos import load_photo

        try:
            image = load_photo(path)
            big, crop = detect_and_crop(image, PARSE_SIZE, path=str(path))
        except NoFaceError as exc:
            report.skipped.append((str(path), "no_face", str(exc)))
            return None
        except PhotoError as exc:
            report.skipped.append((str(path), "unreadable", str(exc)))
            return None
        regions_big = self.parser(big)
        fraction = float(np.mean(regions_big > 0))
        if fraction < self.min_face_fraction:
            report.skipped.append(
                (str(path), "hard_sample", f"{path}: parsed face covers {fraction:.0%} of the crop")
            )
            return None
        small = cv2.resize(big, (self.size, self.size), interpolation=cv2.INTER_AREA)
        regions = cv2.resize(regions_big, (self.size, self.size), interpolation=cv2.INTER_NEAREST)
        crop = _with_size(crop, crop_matrix(crop.box, self.size))
        return np.clip(small, 0, 1).astype(np.float32), regions, crop


def _with_size(crop, matrix: np.ndarray):
    import dataclasses

    return dataclasses.replace(crop, crop_to_original=matrix)

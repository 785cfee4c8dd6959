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

Parsers (``parser=``):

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
from functools import cache
from pathlib import Path

import cv2
import numpy as np

from .. import face_mesh as lm
from ..errors import LapError, NoFaceError, PhotoError
from ..landmarker import find_landmarks, mediapipe_available
from .texture import REGION_BACKGROUND, REGION_BROWS, REGION_EYES, REGION_MOUTH, REGION_SKIN

PHOTO_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".webp")
PARSE_SIZE = 256  # landmarks and Haar eyes are found on a crop this large, then scaled down
MIN_FACE_FRACTION = 0.2
SKIN_CHROMA_TOLERANCE = 4.0  # robust standard deviations of (Cr, Cb) that still count as skin
SKIN_CHROMA_FLOOR = 10.0  # ... but never tighter than this many levels (uniformly lit faces)
SKIN_CR_RANGE, SKIN_CB_RANGE = (130, 180), (70, 135)  # human skin in 8-bit YCrCb, any skin tone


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


# ---------------------------------------------------------------------------------------------
# Region parsing


class MediaPipeParser:
    """Region labels from MediaPipe FaceMesh landmarks."""

    name = "mediapipe"

    def landmarks(self, crop: np.ndarray) -> np.ndarray | None:
        """(468, 2) pixel positions in ``crop`` (float [0, 1] RGB), or None when no face is found:
        :func:`lap_model.landmarker.find_landmarks` (which frames tight crops itself), largest face."""
        faces = find_landmarks(crop)
        return faces[0][: lm.NUM_VERTICES, :2].astype(np.float32) if faces else None

    def __call__(self, crop: np.ndarray) -> np.ndarray:
        points = self.landmarks(crop)
        if points is None:
            return np.zeros(crop.shape[:2], np.uint8)
        return regions_from_landmarks(points, crop.shape[0])


class HaarParser:
    """Template regions aligned on Haar eye detections, skin gated by the photo's own skin colour."""

    name = "haar"

    def __call__(self, crop: np.ndarray) -> np.ndarray:
        size = crop.shape[0]
        points = template_landmarks() * (size - 1)
        eyes = _detect_eye_pair(crop)
        if eyes is not None:
            points = _align_on_eyes(points, eyes)
        regions = regions_from_landmarks(points, size)
        skin = _skin_colour_mask(crop, regions)
        regions[(regions == REGION_SKIN) & ~skin] = REGION_BACKGROUND
        return regions


def make_parser(kind: str = "auto"):
    if kind == "auto":
        kind = "mediapipe" if mediapipe_available() else "haar"
    if kind == "mediapipe":
        if not mediapipe_available():
            raise LapError(
                "parser='mediapipe' needs mediapipe 0.10.21: pip install --no-deps mediapipe==0.10.21 "
                '"protobuf>=4.25.3,<5" absl-py flatbuffers attrs'
            )
        return MediaPipeParser()
    if kind == "haar":
        return HaarParser()
    raise LapError(f"unknown region parser {kind!r}; use 'auto', 'mediapipe' or 'haar'")


def regions_from_landmarks(points: np.ndarray, size: int) -> np.ndarray:
    """Fill the face oval (skin), then brows, eyes and lips over it, from 468 landmark positions."""
    regions = np.zeros((size, size), np.uint8)

    def fill(ids, label):
        poly = np.round(points[list(ids)] * 4).astype(np.int32)
        cv2.fillPoly(regions, [poly], int(label), lineType=cv2.LINE_8, shift=2)

    fill(lm.FACE_OVAL, REGION_SKIN)
    fill(lm.RIGHT_BROW, REGION_BROWS)
    fill(lm.LEFT_BROW, REGION_BROWS)
    fill(lm.RIGHT_EYE, REGION_EYES)
    fill(lm.LEFT_EYE, REGION_EYES)
    fill(lm.LIPS_OUTER, REGION_MOUTH)
    return regions


@cache
def template_landmarks() -> np.ndarray:
    """(468, 2) the template face's landmarks in the canonical framing, in [0, 1] crop coordinates."""
    from ..camera import frame_identity, project
    from .head import head_template, template_to_camera

    positions = head_template().positions
    scale, offset = frame_identity(positions)
    cam = template_to_camera(positions[: lm.NUM_VERTICES], scale, offset)
    return project(cam, 2) / 1.0  # size 2: pixel centres 0 and 1 span the frame, i.e. [0, 1]


def _eye_centres(points: np.ndarray) -> np.ndarray:
    return np.stack([points[list(lm.RIGHT_EYE)].mean(axis=0), points[list(lm.LEFT_EYE)].mean(axis=0)])


@cache
def _eye_cascade() -> cv2.CascadeClassifier:
    path = cv2.data.haarcascades + "haarcascade_eye.xml"
    cascade = cv2.CascadeClassifier(path)
    if cascade.empty():
        raise LapError(f"{path}: OpenCV's Haar eye cascade is missing; reinstall opencv-python-headless<5")
    return cascade


def _detect_eye_pair(crop: np.ndarray) -> np.ndarray | None:
    """(2, 2) centres of the subject's right (image left) and left eye, or None.

    Only detections in the upper half of the crop count, one on each side of the middle, at a
    distance between 0.6x and 1.6x the template's: anything else is a nostril, a brow or a glint.
    """
    size = crop.shape[0]
    grey = cv2.cvtColor(np.clip(crop * 255, 0, 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)
    grey = cv2.equalizeHist(grey)
    found = _eye_cascade().detectMultiScale(
        grey[: size // 2 + size // 10], 1.1, 4, minSize=(size // 12, size // 12)
    )
    centres = np.array([[x + w / 2, y + h / 2] for x, y, w, h in np.asarray(found).reshape(-1, 4)])
    if len(centres) < 2:
        return None
    expected = _eye_centres(template_landmarks() * (size - 1))
    left_side = centres[centres[:, 0] < size / 2]
    right_side = centres[centres[:, 0] >= size / 2]
    if not len(left_side) or not len(right_side):
        return None
    right_eye = left_side[np.argmin(np.linalg.norm(left_side - expected[0], axis=1))]
    left_eye = right_side[np.argmin(np.linalg.norm(right_side - expected[1], axis=1))]
    ratio = np.linalg.norm(left_eye - right_eye) / np.linalg.norm(expected[1] - expected[0])
    if not 0.6 < ratio < 1.6:
        return None
    return np.stack([right_eye, left_eye])


def _align_on_eyes(points: np.ndarray, eyes: np.ndarray) -> np.ndarray:
    """Move template landmarks by the similarity that takes its eye centres onto ``eyes``."""
    src = _eye_centres(points)
    src_vec, dst_vec = src[1] - src[0], eyes[1] - eyes[0]
    scale = np.linalg.norm(dst_vec) / np.linalg.norm(src_vec)
    angle = np.arctan2(dst_vec[1], dst_vec[0]) - np.arctan2(src_vec[1], src_vec[0])
    c, s = np.cos(angle) * scale, np.sin(angle) * scale
    rot = np.array([[c, -s], [s, c]])
    return (points - src.mean(axis=0)) @ rot.T + eyes.mean(axis=0)


def _skin_colour_mask(crop: np.ndarray, regions: np.ndarray) -> np.ndarray:
    """Pixels whose chroma (Cr, Cb) is close to that of the face's own skin (robust statistics)."""
    ycrcb = cv2.cvtColor(np.clip(crop * 255, 0, 255).astype(np.uint8), cv2.COLOR_RGB2YCrCb).astype(np.float32)
    skin = regions == REGION_SKIN
    core = (
        cv2.erode(skin.astype(np.uint8), np.ones((5, 5), np.uint8), iterations=max(1, crop.shape[0] // 32))
        > 0
    )
    if core.sum() < 10:
        return skin
    chroma = ycrcb[..., 1:]
    median = np.median(chroma[core], axis=0)
    spread = 1.4826 * np.median(np.abs(chroma[core] - median), axis=0)
    tolerance = np.maximum(SKIN_CHROMA_TOLERANCE * spread, SKIN_CHROMA_FLOOR)
    close = np.all(np.abs(chroma - median) <= tolerance, axis=-1)
    # The photo's own statistics accept anything when the "face" is not one (a false detection on a
    # wall): skin must also fall in the broad chroma range of human skin (Chai & Ngan 1999).
    cr, cb = chroma[..., 0], chroma[..., 1]
    close &= (
        (cr >= SKIN_CR_RANGE[0])
        & (cr <= SKIN_CR_RANGE[1])
        & (cb >= SKIN_CB_RANGE[0])
        & (cb <= SKIN_CB_RANGE[1])
    )
    close = close.astype(np.uint8)
    # Shadowed pores and stray highlights leave pinholes; a small closing fills them.
    kernel = np.ones((3, 3), np.uint8)
    return cv2.morphologyEx(close, cv2.MORPH_CLOSE, kernel, iterations=max(1, crop.shape[0] // 128)) > 0


# ---------------------------------------------------------------------------------------------
# Loading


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

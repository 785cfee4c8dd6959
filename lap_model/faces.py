"""Find the face in a photo and cut the square crop the model expects.

Finding and framing use MediaPipe FaceMesh (:mod:`lap_model.landmarker`): the crop is the training
framing rule computed on the landmarks themselves (:func:`lap_model.prior.frame_landmarks`: the
oval 234..454 spans 0.75 of the crop, the eye midpoint at 0.40 from the top once the head is turned
frontal), so a crop reproduces the synthetic training framing exactly.  Each photo's landmarks go
into its :class:`~lap_model.results.Crop`, in original and in crop pixels.

When MediaPipe cannot be loaded, OpenCV's Haar cascades (shipped inside opencv-python-headless < 5)
are the fallback, with a warning: the frontal cascade first, the profile cascade (on the photo and
its mirror image) only when no frontal face is found; the box becomes the framing by
``CROP_SCALE`` and ``CROP_OFFSET`` (calibrated by eye), and there are no landmarks.
"""

from __future__ import annotations

from functools import cache
from typing import NamedTuple

import cv2
import numpy as np

from .errors import LapError, NoFaceError
from .results import Crop

# Haar fallback crop rule: side = CROP_SCALE * haar_width, centre = haar_centre + CROP_OFFSET * haar_width.
# Calibrated by eye so that the face oval spans about 75 % of the crop width, centred, eyes a little
# above the middle: the framing of the synthetic training faces (docs/data.md).
CROP_SCALE = 1.35
CROP_OFFSET = (0.0, 0.025)  # (x, y) in units of the Haar box width; +y moves the crop down

# The Haar detector is run on a copy resized into this range: faster on big photos, and able to
# see a face that fills a small, already-cropped photo (its smallest window is 24 px).  A coarser
# copy (320-400 px) halves the time but costs reliability: hit counts drop and, on the astronaut
# beside a smaller copy of herself, a false face gathers a third of the true one's hits and,
# being larger, wins.  So one pass at 640.
DETECT_MAX_SIDE = 640
DETECT_MIN_SIDE = 240
MIN_FACE_FRACTION = 0.08  # ignore detections narrower than this fraction of the photo's short side
# A detection backed by fewer overlapping hits than this share of the best one's is dropped: on the
# test photos true faces gather 14-47 hits, the cascade's false faces (often *larger* than the real
# face, which "largest" would pick) 4-9.
MIN_RELATIVE_HITS = 0.25
SMALL_FACE_PX = 48  # a face narrower than this (original pixels) gets a "blurry result" warning


class FaceBox(NamedTuple):
    """A detector box in original pixels."""

    x: float
    y: float
    w: float
    h: float
    kind: str  # "frontal" | "profile"
    hits: int = 0  # overlapping raw detections merged into this box (the cascade's confidence)

    @property
    def area(self) -> float:
        return self.w * self.h


@cache
def _cascade(name: str) -> cv2.CascadeClassifier:
    path = cv2.data.haarcascades + name
    cascade = cv2.CascadeClassifier(path)
    if cascade.empty():
        raise LapError(f"{path}: OpenCV's Haar cascade is missing; reinstall opencv-python-headless<5")
    return cascade


def detect_faces(image: np.ndarray) -> list[FaceBox]:
    """All faces in an (H, W, 3) [0, 1] image, largest first; profile faces only if no frontal one."""
    grey, scale = _detector_input(image)
    boxes = _run_cascade("haarcascade_frontalface_default.xml", grey, "frontal")
    if not boxes:
        boxes = _run_cascade("haarcascade_profileface.xml", grey, "profile")
        mirrored = _run_cascade("haarcascade_profileface.xml", grey[:, ::-1].copy(), "profile")
        width = grey.shape[1]
        boxes += [b._replace(x=width - b.x - b.w) for b in mirrored]
    boxes = _drop_weak(boxes)
    boxes = [FaceBox(b.x / scale, b.y / scale, b.w / scale, b.h / scale, b.kind, b.hits) for b in boxes]
    return sorted(boxes, key=lambda b: b.area, reverse=True)


def _drop_weak(boxes: list[FaceBox]) -> list[FaceBox]:
    if not boxes:
        return boxes
    best = max(b.hits for b in boxes)
    return [b for b in boxes if b.hits >= MIN_RELATIVE_HITS * best]


def _detector_input(image: np.ndarray) -> tuple[np.ndarray, float]:
    height, width = image.shape[:2]
    scale = min(1.0, DETECT_MAX_SIDE / max(height, width))
    if min(height, width) * scale < DETECT_MIN_SIDE:
        scale = DETECT_MIN_SIDE / min(height, width)
    grey = cv2.cvtColor((np.clip(image, 0, 1) * 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)
    if scale != 1.0:
        size = (max(1, round(width * scale)), max(1, round(height * scale)))
        grey = cv2.resize(grey, size, interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
        scale = grey.shape[1] / width
    # Equalising makes the cascade far less sensitive to exposure (dark or washed-out photos).
    return cv2.equalizeHist(grey), scale


def _run_cascade(name: str, grey: np.ndarray, kind: str) -> list[FaceBox]:
    min_side = max(24, int(MIN_FACE_FRACTION * min(grey.shape)))
    found, hits = _cascade(name).detectMultiScale2(
        grey, scaleFactor=1.1, minNeighbors=5, minSize=(min_side, min_side)
    )
    rects = np.asarray(found).reshape(-1, 4)
    counts = np.asarray(hits).reshape(-1)
    return [
        FaceBox(float(x), float(y), float(w), float(h), kind, int(n))
        for (x, y, w, h), n in zip(rects, counts, strict=True)
    ]


def crop_box_from_face(face: FaceBox) -> tuple[int, int, int, int]:
    """The square crop (x0, y0, x1, y1), in original pixels, that frames ``face`` like the training data."""
    side = max(1, round(CROP_SCALE * face.w))
    cx = face.x + face.w / 2 + CROP_OFFSET[0] * face.w
    cy = face.y + face.h / 2 + CROP_OFFSET[1] * face.w
    x0, y0 = round(cx - side / 2), round(cy - side / 2)
    return (x0, y0, x0 + side, y0 + side)


def centre_square_box(width: int, height: int) -> tuple[int, int, int, int]:
    side = min(width, height)
    x0, y0 = (width - side) // 2, (height - side) // 2
    return (x0, y0, x0 + side, y0 + side)


def crop_matrix(box: tuple[int, int, int, int], size: int) -> np.ndarray:
    """(3, 3) matrix taking crop pixel centres (u, v, 1) at crop size ``size`` to original pixels.

    Pixel centres are aligned (cv2.resize's convention): crop pixel u covers original
    [x0 + u * k, x0 + (u + 1) * k) with k = side / size, so its centre is x0 + (u + 0.5) * k - 0.5.
    """
    x0, y0, x1, _ = box
    k = (x1 - x0) / size
    return np.array(
        [[k, 0.0, x0 + 0.5 * k - 0.5], [0.0, k, y0 + 0.5 * k - 0.5], [0.0, 0.0, 1.0]], dtype=np.float64
    )


def cut_square(image: np.ndarray, box: tuple[int, int, int, int], size: int) -> np.ndarray:
    """The ``box`` of ``image`` resized to (size, size, 3); parts past the border repeat the edge pixels."""
    height, width = image.shape[:2]
    x0, y0, x1, y1 = box
    inside = image[max(y0, 0) : min(y1, height), max(x0, 0) : min(x1, width)]
    if inside.size == 0:  # the box lies wholly outside: repeat the nearest edge pixel
        inside = image[
            np.clip(y0, 0, height - 1) : np.clip(y0, 0, height - 1) + 1,
            np.clip(x0, 0, width - 1) : np.clip(x0, 0, width - 1) + 1,
        ]
        pads = (0, y1 - y0 - 1, 0, x1 - x0 - 1)
    else:
        pads = (max(0, -y0), max(0, y1 - height), max(0, -x0), max(0, x1 - width))
    if any(pads):
        inside = cv2.copyMakeBorder(np.ascontiguousarray(inside), *pads, borderType=cv2.BORDER_REPLICATE)
    side = x1 - x0
    interpolation = cv2.INTER_AREA if side > size else cv2.INTER_CUBIC
    crop = cv2.resize(np.ascontiguousarray(inside), (size, size), interpolation=interpolation)
    return np.clip(crop, 0.0, 1.0).astype(np.float32)


def crop_box_from_landmarks(points: np.ndarray) -> tuple[int, int, int, int]:
    """The square crop (x0, y0, x1, y1), in original pixels, that frames these (>= 468, 3) landmarks
    by the training rule: the canonical frame's rotation centre at the crop's centre, and one crop
    pixel at 64 px = the framing scale."""
    from .prior import PRIOR_SIZE, frame_landmarks

    alignment = frame_landmarks(points)
    side = max(1, round(PRIOR_SIZE * alignment.scale))
    cx, cy = alignment.centre[:2]
    # crop_matrix puts the centre of the crop's middle at x0 + side / 2 - 0.5 (pixel centres aligned)
    x0, y0 = round(cx + 0.5 - side / 2), round(cy + 0.5 - side / 2)
    return (x0, y0, x0 + side, y0 + side)


def landmarks_in_crop(points: np.ndarray, crop_to_original: np.ndarray) -> np.ndarray:
    """(L, 3) landmarks in original pixels -> the crop's pixels (depth w scaled alike)."""
    k = crop_to_original[0, 0]
    uv = (points[:, :2] - crop_to_original[:2, 2]) / k
    return np.concatenate([uv, points[:, 2:] / k], axis=1).astype(np.float32)


def _landmark_face(image: np.ndarray, name: str, warnings: list[str]):
    """(box, landmarks in original pixels) of the largest MediaPipe face; NoFaceError when none."""
    from .landmarker import MIN_FACE_PX, TILED_MAX_SIDE, find_landmarks

    faces = find_landmarks(image)
    if not faces:
        raise NoFaceError(
            name,
            f"no face found (a face must be at least {MIN_FACE_PX} px across and not hidden; a photo over "
            f"{TILED_MAX_SIDE} px is searched at {TILED_MAX_SIDE} px; or use --no-detect for a face crop)",
        )
    if len(faces) > 1:
        warnings.append(f"{name}: {len(faces)} faces found; using the largest")
    points = faces[0]
    width = float(np.linalg.norm(points[454, :2] - points[234, :2]))
    if width < SMALL_FACE_PX:
        warnings.append(f"{name}: the face is only {width:.0f} pixels wide; the result will be blurry")
    return crop_box_from_landmarks(points), points


def _framed_landmarks(image: np.ndarray, name: str, warnings: list[str]):
    """Landmarks of an already framed photo (detect=False), or None (the prior takes the mean face)."""
    from .landmarker import find_landmarks

    faces = find_landmarks(image)
    if not faces:
        warnings.append(f"{name}: MediaPipe found no face landmarks; the mean face is the shape prior")
        return None
    return faces[0]


def use_mediapipe() -> bool:
    from .landmarker import mediapipe_available

    return mediapipe_available()


def detect_and_crop(
    image: np.ndarray, size: int, path: str | None = None, detect: bool = True
) -> tuple[np.ndarray, Crop]:
    """Crop the (largest) face of ``image`` to (size, size, 3) float32 in [0, 1], with its :class:`Crop`.

    ``detect=False`` takes the photo as already framed and uses its centre square (its landmarks are
    still found, for the prior).  Raises :class:`NoFaceError` (naming ``path``) when detection finds
    no face.
    """
    name = path if path is not None else "<array>"
    height, width = image.shape[:2]
    warnings: list[str] = []
    points = None
    if not use_mediapipe():
        warnings.append(f"{name}: MediaPipe cannot be loaded; using the Haar fallback (no landmark prior)")
        box = _haar_box(image, name, warnings) if detect else centre_square_box(width, height)
        detector = "haar" if detect else "none"
    elif detect:
        box, points = _landmark_face(image, name, warnings)
        detector = "mediapipe"
    else:
        box = centre_square_box(width, height)
        points = _framed_landmarks(image, name, warnings)
        detector = "none"
    crop = cut_square(image, box, size)
    matrix = crop_matrix(box, size)
    info = Crop(
        path=name,
        box=tuple(int(v) for v in box),
        original_size=(width, height),
        crop_to_original=matrix,
        detected=detect,
        warnings=tuple(warnings),
        landmarks=None if points is None else points.astype(np.float32),
        landmarks_crop=None if points is None else landmarks_in_crop(points, matrix),
        detector=detector,
    )
    return crop, info


def _haar_box(image: np.ndarray, name: str, warnings: list[str]) -> tuple[int, int, int, int]:
    """The Haar fallback's crop box (NoFaceError when the cascades find nothing)."""
    faces = detect_faces(image)
    if not faces:
        raise NoFaceError(
            name, "no face found (try a frontal photo, or --no-detect for an already-cropped face)"
        )
    face = faces[0]
    if len(faces) > 1:
        warnings.append(f"{name}: {len(faces)} faces found; using the largest")
    if face.kind == "profile":
        warnings.append(f"{name}: no frontal face found; using a profile detection")
    if face.w < SMALL_FACE_PX:
        warnings.append(f"{name}: the face is only {face.w:.0f} pixels wide; the result will be blurry")
    return crop_box_from_face(face)

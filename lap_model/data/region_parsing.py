"""Region labels of a face crop for the relaxed consistency loss (0 background, 1 skin, 2 eyes, 3 brows,
4 mouth), the parsers :mod:`collections` loads real photos with (``make_parser``):

* :class:`MediaPipeParser`: polygons of the face oval, eyes, brows and lips filled from MediaPipe
  FaceMesh's 468 landmarks;
* :class:`HaarParser`: the synthetic template's region polygons in the canonical framing, aligned on
  OpenCV's Haar eye detections when both eyes are found, skin gated by a skin-colour model estimated
  from the cheeks and nose of that photo.
"""

from __future__ import annotations

from functools import cache

import cv2
import numpy as np

from .. import face_mesh as lm
from ..errors import LapError
from ..landmarker import find_landmarks, mediapipe_available
from .texture import REGION_BACKGROUND, REGION_BROWS, REGION_EYES, REGION_MOUTH, REGION_SKIN

SKIN_CHROMA_TOLERANCE = 4.0  # robust standard deviations of (Cr, Cb) that still count as skin
SKIN_CHROMA_FLOOR = 10.0  # ... but never tighter than this many levels (uniformly lit faces)
SKIN_CR_RANGE, SKIN_CB_RANGE = (130, 180), (70, 135)  # human skin in 8-bit YCrCb, any skin tone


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

"""A real face made small in a big photo, as in a group or full-body shot, with its true landmarks.

The face of a sample photo (its landmarks found once, on the photo itself) is cut with the hair and
the neck around it, scaled so that its cheek-to-cheek width (landmarks 234 to 454) is ``face_width``
pixels, and blended with a soft round edge into a plausible background: a smooth colour texture with
fine sensor grain.  The landmarks are carried along by the same scale and shift, so a test can ask
whether the ones the landmarker finds in the big photo lie on the pasted face.  Used by the small-face
tests and ``benchmarks/bench_detection.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

CUT_WIDTHS = 2.4  # the square cut around the face, in cheek-to-cheek widths (hair, neck, shoulders)
TEXTURE_CELL = 24  # the background's colour varies over this many pixels
GRAIN = 6  # the background's per-pixel noise, in 8-bit levels


@dataclass(frozen=True)
class PastedFace:
    """A (H, W, 3) uint8 photo and the pasted face's (478, 3) landmarks in its pixels."""

    image: np.ndarray
    landmarks: np.ndarray
    face_width: float


def background(width: int, height: int, seed: int = 0) -> np.ndarray:
    """A (height, width, 3) uint8 smooth colour texture with grain: neither flat nor face-like."""
    rng = np.random.default_rng(seed)
    coarse = rng.uniform(40, 215, (height // TEXTURE_CELL + 2, width // TEXTURE_CELL + 2, 3))
    smooth = cv2.resize(coarse.astype(np.float32), (width, height), interpolation=cv2.INTER_CUBIC)
    grain = rng.integers(-GRAIN, GRAIN + 1, (height, width, 1), dtype=np.int16)
    return np.clip(smooth.astype(np.int16) + grain, 0, 255).astype(np.uint8)


def paste_face(
    photo: np.ndarray, landmarks: np.ndarray, size: tuple[int, int], face_width: float,
    centre: tuple[float, float] | None = None, seed: int = 0,
) -> PastedFace:  # fmt: skip
    """The face of ``photo`` ((h, w, 3) uint8, its (478, 3) ``landmarks``) ``face_width`` px wide at
    ``centre`` (default: a third of the way across, a little above the middle) of a ``size`` = (width,
    height) background."""
    width, height = size
    own_width = float(np.linalg.norm(landmarks[454, :2] - landmarks[234, :2]))
    middle = landmarks[:468, :2].mean(axis=0)
    half = CUT_WIDTHS * own_width / 2
    x0, y0 = middle - half
    k = face_width / own_width
    side = max(4, round(2 * half * k))
    # the cut's pixel centre i is the photo's point x0 + i / k (pixel centres at integers, as landmarks)
    matrix = np.array([[k, 0.0, -k * x0], [0.0, k, -k * y0]])
    source = cv2.GaussianBlur(photo, (0, 0), 0.5 / k) if k < 1 else photo  # no aliasing when shrunk
    cut = cv2.warpAffine(source, matrix, (side, side), flags=cv2.INTER_CUBIC, borderMode=cv2.BORDER_REPLICATE)
    cx, cy = centre if centre is not None else (width / 3, height * 0.45)
    px, py = round(cx - side / 2), round(cy - side / 2)
    image = background(width, height, seed)
    yy, xx = np.mgrid[:side, :side]
    radius = np.hypot(yy - (side - 1) / 2, xx - (side - 1) / 2) / (side / 2)
    alpha = np.clip((1.0 - radius) * 5.0, 0.0, 1.0)[..., None]  # opaque to 80 % of the radius
    region = image[py : py + side, px : px + side].astype(np.float32)
    image[py : py + side, px : px + side] = (cut * alpha + region * (1 - alpha) + 0.5).astype(np.uint8)
    uv = landmarks[:, :2] * k + matrix[:, 2] + (px, py)
    marks = np.concatenate([uv, landmarks[:, 2:] * k], axis=1)
    return PastedFace(image, marks, face_width)

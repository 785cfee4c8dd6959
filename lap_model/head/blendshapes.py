"""The photo's expression from MediaPipe FaceLandmarker's blendshape model (``assets/face_landmarker.task``).

FaceLandmarker scores ARKit's blendshapes on the face crop itself (``_neutral`` and 51 others).  The
head takes them as its expression weights when it finds the face (``build_head``'s
``expression="auto"``); the bounded landmark fit of :mod:`.fit` is the fallback and the comparison
(``scripts/compare_head_expressions.py``, docs/head.md).
"""

from __future__ import annotations

import hashlib
import threading
from functools import cache
from pathlib import Path

import numpy as np

from .arkit import shape_key_names

TASK = Path(__file__).resolve().parent / "assets" / "face_landmarker.task"
TASK_SHA256 = "64184e229b263107bc2b804c6625db1341ff2bb731874b0bcc2fe6544e0bc9ff"
_lock = threading.Lock()


@cache
def _landmarker():
    """One FaceLandmarker per process (creating it costs more than a detection)."""
    from mediapipe.tasks.python import BaseOptions, vision

    from ..errors import WeightsError

    data = TASK.read_bytes()
    if hashlib.sha256(data).hexdigest() != TASK_SHA256:
        raise WeightsError(f"{TASK}: not the expected FaceLandmarker model (sha256 differs); reinstall")
    options = vision.FaceLandmarkerOptions(base_options=BaseOptions(model_asset_buffer=data),
                                           output_face_blendshapes=True, num_faces=1)  # fmt: skip
    return vision.FaceLandmarker.create_from_options(options)


def blendshape_weights(image: np.ndarray) -> np.ndarray | None:
    """(51,) float32 ARKit weights of the face in ``image`` ((H, W, 3) float in [0, 1] or uint8 RGB),
    in the head's shape-key order, or None when FaceLandmarker finds no face."""
    import mediapipe as mp

    pixels = np.asarray(image)
    if pixels.dtype != np.uint8:
        pixels = (np.clip(pixels, 0.0, 1.0) * 255).round().astype(np.uint8)
    with _lock:  # the landmarker is not re-entrant; the add-on may call from a worker thread
        picture = mp.Image(image_format=mp.ImageFormat.SRGB, data=np.ascontiguousarray(pixels))
        found = _landmarker().detect(picture)
    if not found.face_blendshapes:
        return None
    scores = {c.category_name: float(c.score) for c in found.face_blendshapes[0]}
    return np.array([scores.get(n, 0.0) for n in shape_key_names()], np.float32)

"""Likeness: dlib's face recogniser (a 128-d ResNet embedding; distance < 0.6 means the same person).

Faces are found by dlib's HOG detector, and where it finds none by dlib's CNN detector (MMOD), which
also finds faces turned 50-70 deg away that the frontal HOG detector misses.

A measurement for tests and scripts, not a product dependency: it needs the ``test`` extra
(``dlib-bin`` and ``face-recognition-models``).  The models package's own ``pkg_resources`` import
fails on current setuptools, so its files are found on ``sys.path`` and loaded directly.
"""

from __future__ import annotations

import importlib.util
from functools import cache
from pathlib import Path

import numpy as np

from .errors import LapError

SAME_PERSON = 0.6  # dlib's threshold on the descriptor distance
MIN_DETECT_SIDE = 400  # dlib's HOG detector misses faces in small images: upsample below this


@cache
def _models():
    import dlib

    spec = importlib.util.find_spec("face_recognition_models")
    if spec is None or not spec.submodule_search_locations:
        raise LapError("face-recognition-models is not installed (pip install -e '.[test]')")
    folder = Path(list(spec.submodule_search_locations)[0]) / "models"
    shape = dlib.shape_predictor(str(folder / "shape_predictor_5_face_landmarks.dat"))
    net = dlib.face_recognition_model_v1(str(folder / "dlib_face_recognition_resnet_model_v1.dat"))
    return dlib.get_frontal_face_detector(), shape, net, folder / "mmod_human_face_detector.dat"


@cache
def _turned_face_detector():
    import dlib

    return dlib.cnn_face_detection_model_v1(str(_models()[3]))


def frontal_faces(pixels: np.ndarray) -> list:
    """dlib rectangles of the faces that the HOG detector finds in (H, W, 3) uint8 RGB ``pixels``."""
    return list(_models()[0](pixels, 1))


def find_faces(pixels: np.ndarray) -> list:
    """dlib rectangles of the faces in (H, W, 3) uint8 RGB ``pixels``: the HOG detector's, or, where it
    finds none, the CNN detector's (slower, a second or so on a CPU, and it finds turned faces)."""
    faces = frontal_faces(pixels)
    if faces:
        return faces
    return [found.rect for found in _turned_face_detector()(pixels, 1)]


def as_uint8(image: np.ndarray) -> np.ndarray:
    import cv2

    pixels = np.round(np.clip(image, 0.0, 1.0) * 255).astype(np.uint8)
    short = min(pixels.shape[:2])
    if short < MIN_DETECT_SIDE:
        factor = MIN_DETECT_SIDE / short
        size = (round(pixels.shape[1] * factor), round(pixels.shape[0] * factor))
        pixels = cv2.resize(pixels, size, interpolation=cv2.INTER_CUBIC)
    return np.ascontiguousarray(pixels)


def face_descriptor(image: np.ndarray) -> np.ndarray | None:
    """The 128-d descriptor of the largest face dlib finds in an (H, W, 3) [0, 1] RGB image, or None."""
    _, shape, net, _ = _models()
    pixels = as_uint8(image)
    faces = find_faces(pixels)
    if not faces:
        return None
    face = max(faces, key=lambda r: r.width() * r.height())
    return np.asarray(net.compute_face_descriptor(pixels, shape(pixels, face)), dtype=np.float64)


def distance(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)))

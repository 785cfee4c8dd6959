"""MediaPipe FaceMesh (0.10.21, its tflite models ship in the wheel): 478 3D landmarks per face.

:func:`find_landmarks` returns every face's landmarks in the photo's own pixels: (478, 3) float64
with u, v pixel centres and w the relative depth on the same pixel scale (smaller = nearer), the
first 468 the canonical mesh's vertices, the last 10 the irises.

Robustness: FaceMesh's detector misses faces that fill the whole frame and strongly rolled heads,
so the photo is framed by a replicated border, and when nothing is found it is retried rotated by
+-30 and +-60 degrees (the landmarks are rotated back).  Big photos are processed at
``PROCESS_MAX_SIDE``.
"""

from __future__ import annotations

import threading
from functools import cache

import cv2
import numpy as np

from .errors import LapError

PROCESS_MAX_SIDE = 640  # bigger photos are downscaled for the landmarker (it works at 192 px inside)
PROCESS_MIN_SIDE = 128  # tiny photos (64 px training renders) are upscaled: the detector needs ~100 px
BORDER_FRACTION = 0.5  # replicated border on every side, as a share of the longer side
RETRY_ANGLES = (30.0, -30.0, 60.0, -60.0)
MAX_FACES = 4
NUM_LANDMARKS = 478

_lock = threading.Lock()  # one FaceMesh graph is not re-entrant


def mediapipe_available() -> bool:
    try:
        import mediapipe  # noqa: F401
    except Exception:  # noqa: BLE001 - any import failure means "use the fallback"
        return False
    return True


@cache
def _face_mesh():
    try:
        import mediapipe as mp
    except Exception as exc:  # noqa: BLE001
        raise LapError(
            "MediaPipe is not installed or cannot be imported "
            f"({type(exc).__name__}: {exc}); install it with scripts/setup.sh "
            "(pip install --no-deps mediapipe==0.10.21 'protobuf>=4.25.3,<5' absl-py flatbuffers attrs)"
        ) from None
    return mp.solutions.face_mesh.FaceMesh(
        static_image_mode=True, refine_landmarks=True, max_num_faces=MAX_FACES, min_detection_confidence=0.5
    )


def _to_uint8(image: np.ndarray) -> np.ndarray:
    if image.dtype == np.uint8:
        return np.ascontiguousarray(image[..., :3])
    return np.ascontiguousarray((np.clip(image[..., :3], 0, 1) * 255 + 0.5).astype(np.uint8))


def _scaled(image: np.ndarray) -> tuple[np.ndarray, float]:
    h, w = image.shape[:2]
    scale = min(1.0, PROCESS_MAX_SIDE / max(h, w))
    if max(h, w) * scale < PROCESS_MIN_SIDE:
        scale = PROCESS_MIN_SIDE / max(h, w)
    if scale == 1.0:
        return image, 1.0
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_CUBIC
    return cv2.resize(image, size, interpolation=interp), size[0] / w


def _run(pixels: np.ndarray) -> list[np.ndarray]:
    """Landmarks of every face in ``pixels`` (uint8 RGB), in its pixels, largest face first."""
    h, w = pixels.shape[:2]
    with _lock:
        result = _face_mesh().process(pixels)
    faces = []
    for face in result.multi_face_landmarks or ():
        pts = np.array([(p.x, p.y, p.z) for p in face.landmark], np.float64)
        # MediaPipe's x, y are normalised by width and height; z is on the scale of x.
        faces.append(pts * np.array([w, h, w]) - np.array([0.5, 0.5, 0.0]))
    return sorted(faces, key=_face_size, reverse=True)


def _face_size(points: np.ndarray) -> float:
    return float(np.ptp(points[:468, 0]) * np.ptp(points[:468, 1]))


def _rotated_run(framed: np.ndarray, angle: float) -> list[np.ndarray]:
    h, w = framed.shape[:2]
    centre = ((w - 1) / 2, (h - 1) / 2)
    forward = cv2.getRotationMatrix2D(centre, angle, 1.0)
    turned = cv2.warpAffine(framed, forward, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    faces = _run(turned)
    back = cv2.invertAffineTransform(forward)
    out = []
    for pts in faces:
        uv = pts[:, :2] @ back[:, :2].T + back[:, 2]
        out.append(np.concatenate([uv, pts[:, 2:]], axis=1))
    return out


def find_landmarks(image: np.ndarray) -> list[np.ndarray]:
    """Every face's (478, 3) landmarks in ``image``'s pixels ((H, W, 3) float [0, 1] or uint8), largest
    first; [] when there is none."""
    small, scale = _scaled(_to_uint8(image))
    pad = int(BORDER_FRACTION * max(small.shape[:2]))
    framed = cv2.copyMakeBorder(small, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
    faces = _run(framed)
    for angle in RETRY_ANGLES:
        if faces:
            break
        faces = _rotated_run(framed, angle)
    # back to the photo's pixels: remove the border, undo the scaling (pixel centres aligned)
    return [
        np.concatenate([(f[:, :2] - pad + 0.5) / scale - 0.5, f[:, 2:] / scale], axis=1) for f in faces
    ]

"""MediaPipe FaceMesh (0.10.21, its tflite models ship in the wheel): 478 3D landmarks per face.

:func:`find_landmarks` returns every face's landmarks in the photo's own pixels: (478, 3) float64
with u, v pixel centres and w the relative depth on the same pixel scale (smaller = nearer), the
first 468 the canonical mesh's vertices, the last 10 the irises.

Finding: MediaPipe's full-range face detector finds every face (so that several faces can be
reported), and FaceMesh runs on a margin around each box.  FaceMesh's own detector is the fallback
chain, until a face is found: the photo as it is; framed by a replicated border (tight crops, which
the detectors miss); rotated by +-30 and +-60 degrees (rolled heads; the landmarks are rotated
back).  Big photos are processed at ``PROCESS_MAX_SIDE``.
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
DETECTION_MARGIN = 2.2  # FaceMesh runs on a square this many detector boxes wide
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
def _face_detector():
    import mediapipe as mp

    return mp.solutions.face_detection.FaceDetection(model_selection=1, min_detection_confidence=0.5)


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


def _shifted(faces: list[np.ndarray], dx: float, dy: float) -> list[np.ndarray]:
    return [f + np.array([dx, dy, 0.0]) for f in faces]


def _padded_run(pixels: np.ndarray, angles=(0.0,)) -> list[np.ndarray]:
    """FaceMesh on ``pixels`` framed by a replicated border (optionally rotated), in ``pixels``' frame."""
    pad = int(BORDER_FRACTION * max(pixels.shape[:2]))
    framed = cv2.copyMakeBorder(pixels, pad, pad, pad, pad, cv2.BORDER_REPLICATE)
    for angle in angles:
        faces = _run(framed) if angle == 0 else _rotated_run(framed, angle)
        if faces:
            return _shifted(faces, -pad, -pad)
    return []


def _detections(pixels: np.ndarray) -> list[tuple[float, float, float]]:
    """(centre x, centre y, side) of every face the full-range detector finds, largest first."""
    with _lock:
        result = _face_detector().process(pixels)
    h, w = pixels.shape[:2]
    out = []
    for d in result.detections or ():
        b = d.location_data.relative_bounding_box
        out.append(((b.xmin + b.width / 2) * w, (b.ymin + b.height / 2) * h, max(b.width * w, b.height * h)))
    return sorted(out, key=lambda c: c[2], reverse=True)


def _mesh_in_box(pixels: np.ndarray, cx: float, cy: float, side: float) -> list[np.ndarray]:
    """FaceMesh on a square cut of ``DETECTION_MARGIN`` x the detector's box; the largest face in it."""
    half = int(side * DETECTION_MARGIN / 2)
    x0, y0 = int(cx) - half, int(cy) - half
    grown = cv2.copyMakeBorder(pixels, 2 * half, 2 * half, 2 * half, 2 * half, cv2.BORDER_REPLICATE)
    cut = np.ascontiguousarray(grown[y0 + 2 * half : y0 + 4 * half, x0 + 2 * half : x0 + 4 * half])
    faces = _run(cut) or _padded_run(cut)
    return _shifted(faces[:1], x0, y0)


def _detector_run(pixels: np.ndarray) -> list[np.ndarray]:
    """Landmarks of every face the full-range detector finds (up to ``MAX_FACES``), largest first."""
    faces = []
    for cx, cy, side in _detections(pixels)[:MAX_FACES]:
        faces += _mesh_in_box(pixels, cx, cy, side)
    return sorted(faces, key=_face_size, reverse=True)


def find_landmarks(image: np.ndarray) -> list[np.ndarray]:
    """Every face's (478, 3) landmarks in ``image``'s pixels ((H, W, 3) float [0, 1] or uint8), largest
    first; [] when there is none."""
    small, scale = _scaled(_to_uint8(image))
    faces = _detector_run(small)
    if not faces:
        faces = _run(small)
    if not faces:
        faces = _padded_run(small)
    if not faces:
        faces = _padded_run(small, RETRY_ANGLES)
    # back to the photo's pixels: undo the scaling (pixel centres aligned)
    return [np.concatenate([(f[:, :2] + 0.5) / scale - 0.5, f[:, 2:] / scale], axis=1) for f in faces]

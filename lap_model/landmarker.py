"""MediaPipe FaceMesh (0.10.21, its tflite models ship in the wheel): 478 3D landmarks per face.

:func:`find_landmarks` returns every face's landmarks in the photo's own pixels: (478, 3) float64
with u, v pixel centres and w the relative depth on the same pixel scale (smaller = nearer), the
first 468 the canonical mesh's vertices, the last 10 the irises.

Finding: MediaPipe's full-range face detector finds every face (so that several faces can be
reported), and FaceMesh runs on a margin around each box.  FaceMesh's own detector is the fallback
chain, until a face is found: the photo as it is; framed by a replicated border (tight crops, which
the detectors miss); rotated by +-30 and +-60 degrees (rolled heads; the landmarks are rotated
back).  Big photos are processed at ``PROCESS_MAX_SIDE``.

A face that is small in a big photo (a group or full-body shot: 90 px in 3000 x 2000) is too small
once the photo is at 640 px.  When that first pass finds nothing in a photo bigger than 640 px, a
second pass looks for faces of ``MIN_FACE_PX`` and more (in photos up to ``TILED_MAX_SIDE``): the
detector runs on overlapping tiles of the photo at full resolution and at a few smaller levels of a
pyramid, and FaceMesh on the full-resolution pixels around each candidate.  Ordinary photos never pay
for it.
"""

from __future__ import annotations

import queue
import threading
from contextlib import contextmanager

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
MIN_FACE_PX = 60  # the second pass finds faces this wide (cheek to cheek, original pixels) and wider
TILED_MAX_SIDE = 8000  # ... in photos up to this long side; bigger photos are searched at this size
# The detector finds a face whose cheek-to-cheek width is 7 % of the tile it sees (54 px of 768);
# neighbouring tiles share TILE_OVERLAP, so a face up to that size lies whole in one of them, and
# each pyramid level is LEVEL_STEP smaller, so that the levels' face sizes meet.
TILE, TILE_OVERLAP, LEVEL_STEP = 768, 256, 3
LEVEL_MIN_SIDE = 900  # a level this small shows no face that the first pass's 640 px photo misses
MAX_CANDIDATES = 3 * MAX_FACES  # FaceMesh confirms at most this many of the tiles' detections

GRAPHS = 2  # MediaPipe graphs of each kind at most: photos are searched this many at a time


class GraphPool:
    """At most ``GRAPHS`` MediaPipe graphs of one kind, lent to one thread at a time: a graph is not
    re-entrant, but two graphs run side by side (MediaPipe releases the GIL), so two photos are
    searched at once on two cores.  Graphs are made on first need and kept."""

    def __init__(self, make):
        self._make, self._idle, self._made, self._lock = make, queue.LifoQueue(), 0, threading.Lock()

    def made(self) -> int:
        """How many graphs have been made (at most ``GRAPHS``)."""
        return self._made

    @contextmanager
    def borrowed(self):
        graph = self._take()
        try:
            yield graph
        finally:
            self._idle.put(graph)

    def _take(self):
        try:
            return self._idle.get_nowait()
        except queue.Empty:
            pass
        with self._lock:
            fresh = self._made < GRAPHS
            self._made += fresh
        if not fresh:
            return self._idle.get()
        try:
            return self._make()
        except BaseException:
            with self._lock:  # the slot is free again (MediaPipe missing, say): nobody waits for it
                self._made -= 1
            raise


def mediapipe_available() -> bool:
    try:
        import mediapipe  # noqa: F401
    except Exception:  # noqa: BLE001 - any import failure means "use the fallback"
        return False
    return True


def _new_face_detector():
    import mediapipe as mp

    return mp.solutions.face_detection.FaceDetection(model_selection=1, min_detection_confidence=0.5)


def _new_face_mesh():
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


_FACE_DETECTORS, _FACE_MESHES = GraphPool(_new_face_detector), GraphPool(_new_face_mesh)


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
    with _FACE_MESHES.borrowed() as mesh:
        result = mesh.process(pixels)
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
    with _FACE_DETECTORS.borrowed() as detector:
        result = detector.process(pixels)
    h, w = pixels.shape[:2]
    out = []
    for d in result.detections or ():
        b = d.location_data.relative_bounding_box
        out.append(((b.xmin + b.width / 2) * w, (b.ymin + b.height / 2) * h, max(b.width * w, b.height * h)))
    return sorted(out, key=lambda c: c[2], reverse=True)


def _square_cut(pixels: np.ndarray, x0: int, y0: int, side: int) -> np.ndarray:
    """``pixels[y0 : y0 + side, x0 : x0 + side]``, what lies outside the photo its replicated edge (only
    the cut is copied: a big photo is never copied whole)."""
    h, w = pixels.shape[:2]
    xa, ya = min(max(x0, 0), w - 1), min(max(y0, 0), h - 1)
    xb, yb = max(min(x0 + side, w), xa + 1), max(min(y0 + side, h), ya + 1)
    inside = np.ascontiguousarray(pixels[ya:yb, xa:xb])
    pads = (ya - y0, y0 + side - yb, xa - x0, x0 + side - xb)
    return cv2.copyMakeBorder(inside, *pads, cv2.BORDER_REPLICATE) if any(pads) else inside


def _mesh_in_box(pixels: np.ndarray, cx: float, cy: float, side: float) -> list[np.ndarray]:
    """FaceMesh on a square cut of ``DETECTION_MARGIN`` x the detector's box; the largest face in it."""
    half = int(side * DETECTION_MARGIN / 2)
    x0, y0 = int(cx) - half, int(cy) - half
    cut = _square_cut(pixels, x0, y0, 2 * half)
    faces = _run(cut) or _padded_run(cut)
    return _shifted(faces[:1], x0, y0)


def _detector_run(pixels: np.ndarray) -> list[np.ndarray]:
    """Landmarks of every face the full-range detector finds (up to ``MAX_FACES``), largest first."""
    faces = []
    for cx, cy, side in _detections(pixels)[:MAX_FACES]:
        faces += _mesh_in_box(pixels, cx, cy, side)
    return sorted(faces, key=_face_size, reverse=True)


def _first_pass(small: np.ndarray) -> list[np.ndarray]:
    """The photo at ``PROCESS_MAX_SIDE``: the detector, then FaceMesh's own detector as it is, framed,
    rotated."""
    faces = _detector_run(small)
    if not faces:
        faces = _run(small)
    if not faces:
        faces = _padded_run(small)
    if not faces:
        faces = _padded_run(small, RETRY_ANGLES)
    return faces


def _tile_origins(length: int) -> list[int]:
    """Where the tiles along one side of ``length`` pixels start: ``TILE`` wide, sharing ``TILE_OVERLAP``."""
    if length <= TILE:
        return [0]
    count = -(-(length - TILE) // (TILE - TILE_OVERLAP)) + 1
    return [round(v) for v in np.linspace(0, length - TILE, count)]


def _pyramid(pixels: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """(level, its pixel size in ``pixels``' pixels): ``pixels`` itself, then each ``LEVEL_STEP`` smaller
    while the first pass's photo does not already show the faces a level would (up to ~900 px)."""
    levels, level, factor = [(pixels, 1.0)], pixels, 1.0
    while True:
        h, w = level.shape[:2]
        size = (max(1, round(w / LEVEL_STEP)), max(1, round(h / LEVEL_STEP)))
        if max(size) <= LEVEL_MIN_SIDE:
            return levels
        factor *= w / size[0]
        level = cv2.resize(level, size, interpolation=cv2.INTER_AREA)
        levels.append((level, factor))


def _level_detections(level: np.ndarray, factor: float) -> list[tuple[float, float, float]]:
    """(centre x, centre y, side), in the full photo's pixels, of what the detector finds in the tiles
    of one pyramid level."""
    found = []
    h, w = level.shape[:2]
    for y0 in _tile_origins(h):
        for x0 in _tile_origins(w):
            tile = np.ascontiguousarray(level[y0 : y0 + TILE, x0 : x0 + TILE])
            for cx, cy, side in _detections(tile):
                found.append(((x0 + cx) * factor, (y0 + cy) * factor, side * factor))
    return found


def _distinct(boxes: list[tuple[float, float, float]]) -> list[tuple[float, float, float]]:
    """The largest of each group of boxes on one face (neighbouring tiles and levels see it twice)."""
    kept: list[tuple[float, float, float]] = []
    for box in sorted(boxes, key=lambda b: b[2], reverse=True):
        if all(np.hypot(box[0] - k[0], box[1] - k[1]) > 0.5 * k[2] for k in kept):
            kept.append(box)
    return kept


def _confirmed(pixels: np.ndarray, boxes: list[tuple[float, float, float]]) -> list[np.ndarray]:
    """The landmarks FaceMesh finds around the largest ``MAX_CANDIDATES`` boxes, at ``pixels``'
    resolution (up to ``MAX_FACES``, one a face), largest first."""
    faces = []
    for cx, cy, side in _distinct(boxes)[:MAX_CANDIDATES]:
        centres = [f[:468, :2].mean(axis=0) for f in faces]
        for face in _mesh_in_box(pixels, cx, cy, side):  # one candidate's face may be another's
            if all(np.linalg.norm(face[:468, :2].mean(axis=0) - c) > side / 2 for c in centres):
                faces.append(face)
        if len(faces) >= MAX_FACES:
            break
    return sorted(faces, key=_face_size, reverse=True)


def _tiled_run(pixels: np.ndarray) -> list[np.ndarray]:
    """The second pass: the pyramid's levels coarsest first (the fewest tiles, the biggest faces) until
    one holds a face that FaceMesh confirms."""
    for level, factor in reversed(_pyramid(pixels)):
        faces = _confirmed(pixels, _level_detections(level, factor))
        if faces:
            return faces
    return []


def _limited(pixels: np.ndarray, max_side: int) -> tuple[np.ndarray, float]:
    """``pixels`` no longer than ``max_side`` (downscaled when it is), and the scale applied."""
    h, w = pixels.shape[:2]
    if max(h, w) <= max_side:
        return pixels, 1.0
    size = (max(1, round(w * max_side / max(h, w))), max(1, round(h * max_side / max(h, w))))
    return cv2.resize(pixels, size, interpolation=cv2.INTER_AREA), size[0] / w


def find_landmarks(image: np.ndarray, small_faces: bool = True) -> list[np.ndarray]:
    """Every face's (478, 3) landmarks in ``image``'s pixels ((H, W, 3) float [0, 1] or uint8), largest
    first; [] when there is none.  ``small_faces=False`` leaves out the second pass (the tiles), which
    runs only when the first finds nothing in a photo bigger than ``PROCESS_MAX_SIDE``."""
    pixels = _to_uint8(image)
    small, scale = _scaled(pixels)
    faces = _first_pass(small)
    if not faces and small_faces and scale < 1:
        big, scale = _limited(pixels, TILED_MAX_SIDE)
        faces = _tiled_run(big)
    # back to the photo's pixels: undo the scaling (pixel centres aligned)
    return [np.concatenate([(f[:, :2] + 0.5) / scale - 0.5, f[:, 2:] / scale], axis=1) for f in faces]

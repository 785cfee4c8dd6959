"""MediaPipe's 468-vertex canonical face mesh: the asset's loader and the mesh's named vertex groups.

The asset (``data/assets/canonical_face_mesh.npz``; its source and licence in ``data/assets/SOURCES.md``)
is read here, by the runtime (the landmark prior) and the synthetic generator alike.  The contours are
MediaPipe's own (``face_mesh_connections.py``, Apache-2.0, The MediaPipe Authors), written as ordered
loops.  "Right" and "left" are the subject's: the subject's right eye appears on the image left.  The
same indices address the landmarks MediaPipe FaceMesh detects in a photo, which is what
``data/collections.py`` uses to cut region masks from real photos.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import LapError

ASSET = Path(__file__).parent / "data" / "assets" / "canonical_face_mesh.npz"
NUM_VERTICES = 468

# Eye openings, ordered around the loop: upper lid from the outer to the inner corner, then the
# lower lid back.  UPPER/LOWER pairs share their corners and run in the same direction.
RIGHT_EYE_UPPER = (33, 246, 161, 160, 159, 158, 157, 173, 133)
RIGHT_EYE_LOWER = (33, 7, 163, 144, 145, 153, 154, 155, 133)
LEFT_EYE_UPPER = (263, 466, 388, 387, 386, 385, 384, 398, 362)
LEFT_EYE_LOWER = (263, 249, 390, 373, 374, 380, 381, 382, 362)

RIGHT_BROW_UPPER = (70, 63, 105, 66, 107)
RIGHT_BROW_LOWER = (46, 53, 52, 65, 55)
LEFT_BROW_UPPER = (300, 293, 334, 296, 336)
LEFT_BROW_LOWER = (276, 283, 282, 295, 285)

# Lips: outer and inner contours from the right corner to the left corner.
LIPS_OUTER_UPPER = (61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291)
LIPS_OUTER_LOWER = (61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291)
LIPS_INNER_UPPER = (78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308)
LIPS_INNER_LOWER = (78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308)

# The face oval, the mesh's only boundary loop, clockwise in the image starting at the forehead.
FACE_OVAL = (
    10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377,
    152, 148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109,
)  # fmt: skip

NOSE_TIP = 4
NOSE_BRIDGE_TOP = 168
NOSE_BASE = 2
CHIN = 152
FOREHEAD_TOP = 10
RIGHT_CHEEK_EDGE, LEFT_CHEEK_EDGE = 234, 454  # the widest points, before the ears: the framing width
MOUTH_RIGHT_CORNER = 61
MOUTH_LEFT_CORNER = 291


def loop(upper: tuple[int, ...], lower: tuple[int, ...]) -> tuple[int, ...]:
    """A closed contour from an upper and a lower line that share their end points."""
    return tuple(upper) + tuple(reversed(lower[1:-1]))


RIGHT_EYE = loop(RIGHT_EYE_UPPER, RIGHT_EYE_LOWER)
LEFT_EYE = loop(LEFT_EYE_UPPER, LEFT_EYE_LOWER)
RIGHT_BROW = tuple(RIGHT_BROW_UPPER) + tuple(reversed(RIGHT_BROW_LOWER))
LEFT_BROW = tuple(LEFT_BROW_UPPER) + tuple(reversed(LEFT_BROW_LOWER))
LIPS_OUTER = loop(LIPS_OUTER_UPPER, LIPS_OUTER_LOWER)
LIPS_INNER = loop(LIPS_INNER_UPPER, LIPS_INNER_LOWER)


def load_canonical_mesh(path: Path = ASSET) -> dict[str, np.ndarray]:
    """MediaPipe's canonical face mesh: vertices (468, 3), uvs (468, 2), triangles (898, 3)."""
    try:
        with np.load(path) as data:
            mesh = {k: data[k] for k in ("vertices", "uvs", "triangles")}
    except FileNotFoundError:
        raise LapError(
            f"{path}: the canonical face mesh asset is missing; "
            "run python -m lap_model.data.extract_canonical_mesh"
        ) from None
    except (KeyError, ValueError) as exc:
        raise LapError(f"{path}: not a canonical face mesh asset ({exc})") from None
    if mesh["vertices"].shape != (NUM_VERTICES, 3):
        raise LapError(f"{path}: expected 468 vertices, found {mesh['vertices'].shape}")
    return mesh

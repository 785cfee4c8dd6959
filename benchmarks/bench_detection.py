"""Benchmark finding faces: the single pass at 640 px (before) beside it with the tiled second pass.

    python benchmarks/bench_detection.py [--repeats 3] [--threads 2]

``find_landmarks(image, small_faces=False)`` is the single pass (the photo at 640 px: detector,
FaceMesh, framed and rotated fallbacks), as it was before the second pass; the default adds the
second pass, which runs only when the first finds nothing in a photo over 640 px.  Each photo is a
float32 array as ``load_photo`` gives it (the conversion is part of the time), the two runs alternate,
and the median of ``--repeats`` is printed with whether a face was found and, for a pasted face, the
median landmark error in units of its width.

Photos: the two samples (ordinary photos); the astronaut's face pasted 900 px wide into 4000 x 3000
(an ordinary phone portrait); pasted small (213 px in 4000 x 3000, 90 px in 3000 x 2000, 60 px in
6000 x 4000 and in 8000 x 6000; :mod:`lap_model.data.pasted`); and 6000 x 4000 with no face, the
second pass's worst case (every tile of every level).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]

SAMPLES = [REPO / "samples" / "astronaut.png", REPO / "samples" / "grace_hopper.jpg"]
# (photo width, height), the face's cheek-to-cheek width
PASTED = [((4000, 3000), 900), ((4000, 3000), 213), ((3000, 2000), 90), ((6000, 4000), 60),
          ((8000, 6000), 60)]  # fmt: skip


def _photos() -> list[tuple[str, np.ndarray, np.ndarray | None, float]]:
    """(name, float32 photo, true landmarks or None, face width)."""
    from lap_model.data.pasted import background, paste_face
    from lap_model.landmarker import find_landmarks
    from lap_model.photos import load_photo

    out = [(path.name, load_photo(str(path)), None, 0.0) for path in SAMPLES]
    face = (out[0][1] * 255 + 0.5).astype(np.uint8)
    marks = find_landmarks(face)[0]
    for (w, h), width in PASTED:
        pasted = paste_face(face, marks, (w, h), width)
        image = pasted.image.astype(np.float32) / 255
        out.append((f"{width} px face, {w}x{h}", image, pasted.landmarks, width))
    out.append(("no face, 6000x4000", background(6000, 4000).astype(np.float32) / 255, None, 0.0))
    return out


def _timed(fn) -> tuple[float, list]:
    start = time.perf_counter()
    result = fn()
    return time.perf_counter() - start, result


def _outcome(faces: list, truth: np.ndarray | None, width: float) -> str:
    if not faces:
        return "none"
    if truth is None:
        return f"{len(faces)} face(s)"
    error = np.median(np.linalg.norm(faces[0][:468, :2] - truth[:468, :2], axis=1)) / width
    return f"found, err {error:.3f}"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args(argv)
    cv2.setNumThreads(args.threads)
    from lap_model.landmarker import find_landmarks

    photos = _photos()
    find_landmarks(photos[0][1])  # warm up: the MediaPipe graphs load on first use
    print(f"{'photo':<26} {'single pass (before)':>30} {'with the second pass':>30}")
    for name, image, truth, width in photos:
        times: dict[bool, list[float]] = {False: [], True: []}
        found: dict[bool, list] = {}
        for _ in range(args.repeats):
            for second in (False, True):
                seconds, found[second] = _timed(lambda i=image, s=second: find_landmarks(i, small_faces=s))
                times[second].append(seconds)
        cells = [f"{1000 * statistics.median(times[s]):8.0f} ms  {_outcome(found[s], truth, width):<16}"
                 for s in (False, True)]  # fmt: skip
        print(f"{name:<26} {cells[0]:>30} {cells[1]:>30}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

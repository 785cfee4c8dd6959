"""Benchmark finding, framing and the landmark prior against the Haar detector, and photo -> mesh arrays.

    python benchmarks/bench_prior.py [--repeats 5] [--threads 2] [--baseline lap-prior-0.2.0]

Per photo (the two sample photos and rolled copies of them, 6 photos), the median over repeats of:
- the Haar cascades (the v0.1.0 detector, the baseline), detection only;
- MediaPipe: detection + 478 landmarks (``find_landmarks``), the crop by the framing rule, and the
  landmark prior of the photo (canonical depth, mask, pose);
- photo -> mesh arrays at 128 px with the shipped model: load, find, crop, prior, networks, mesh
  (``texture="model"``: the photo texture is issue 10's own budget, measured by bench_texture.py),
  and the same with the photo texture; beside it, the same mesh path with ``--baseline`` (a registered
  model: v0.2.0's ``lap-prior-0.2.0``, no pixel-aligned residual, the cost of the residual; or
  ``lap-canonical-0.9.0``, the default before the ICT retraining).
Targets (issue 9): detection + landmarks + prior <= 25 ms per photo; photo -> mesh arrays <= 0.12 s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]

SAMPLES = [REPO / "samples" / "astronaut.png", REPO / "samples" / "grace_hopper.jpg"]


def _photos() -> list[np.ndarray]:
    from lap_model.photos import load_photo

    out = []
    for path in SAMPLES:
        image = load_photo(str(path))
        h, w = image.shape[:2]
        out.append(image)
        for angle in (30, -45):
            m = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), angle, 1.0)
            out.append(cv2.warpAffine(image, m, (w, h), borderMode=cv2.BORDER_REFLECT))
    return out


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def _landmarks_and_prior(image):
    from lap_model.config import RendererConfig
    from lap_model.faces import crop_box_from_landmarks, crop_matrix, landmarks_in_crop
    from lap_model.landmarker import find_landmarks
    from lap_model.prior import photo_prior

    points = find_landmarks(image)[0]
    box = crop_box_from_landmarks(points)
    in_crop = landmarks_in_crop(points, crop_matrix(box, 64))
    return photo_prior(in_crop, 64, RendererConfig())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--baseline", default="lap-prior-0.2.0", help="a registered model beside the shipped one")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    from lap_model.faces import detect_faces
    from lap_model.landmarker import find_landmarks
    from lap_model.mesh import face_mesh
    from lap_model.reconstruct import load_model, reconstruct

    photos = _photos()
    find_landmarks(photos[0]), detect_faces(photos[0])  # warm both up (model loading)
    haar = [_median_ms(lambda im=im: detect_faces(im), args.repeats) for im in photos]
    ours = [_median_ms(lambda im=im: _landmarks_and_prior(im), args.repeats) for im in photos]
    landmarks_only = [_median_ms(lambda im=im: find_landmarks(im), args.repeats) for im in photos]
    from lap_model.weights import registry_entry

    model = load_model()
    before = load_model(str(registry_entry(args.baseline).path))

    def to_mesh(image, texture, which=model):
        rec = reconstruct([image], resolution=128, model=which, texture=texture)
        return face_mesh(rec.depth, rec.fov_deg, rec.face_mask)

    to_mesh(photos[0], "model"), to_mesh(photos[0], "model", before)
    mesh_ms = [_median_ms(lambda im=im: to_mesh(im, "model"), args.repeats) for im in photos]
    before_ms = [_median_ms(lambda im=im: to_mesh(im, "model", before), args.repeats) for im in photos]
    asset_ms = [_median_ms(lambda im=im: to_mesh(im, "photos"), max(1, args.repeats // 2)) for im in photos]
    print(f"threads={args.threads}, {len(photos)} photos (2 samples + rolled copies), "
          f"median of {args.repeats}")
    print("| per photo | median ms | max ms | target |")
    print("|---|---|---|---|")
    rows = [
        ("Haar cascades, detection only (v0.1.0 baseline)", haar, ""),
        ("MediaPipe detection + landmarks", landmarks_only, ""),
        ("MediaPipe detection + landmarks + crop + prior", ours, "<= 25"),
        ("photo -> mesh arrays at 128 px (network albedo)", mesh_ms, "<= 120"),
        (f"the same with {args.baseline}", before_ms, ""),
        ("photo -> mesh arrays at 128 px + photo texture 512", asset_ms, ""),
    ]
    for name, values, target in rows:
        print(f"| {name} | {statistics.median(values):.1f} | {max(values):.1f} | {target} |")
    print(f"model: {model.model_id} {model.version}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

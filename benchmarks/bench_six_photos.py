"""Six photos of one person -> a finished Blender scene (collection fit and photo texture included),
beside one photo, in the same Blender (bpy) process.

    OMP_NUM_THREADS=2 python benchmarks/bench_six_photos.py [--runs 5] [--identity 40]

The six photos are a held-out synthetic collection (``SyntheticFaces().heldout_index(identity)``,
difficulty 0.6) written as 128 px PNG files, so that every stage the add-on runs is timed: load, detect
(MediaPipe), the networks, the collection fit, the photo texture, the mesh and the scene build
(``api.compute`` + ``api.build``, what ``lap.reconstruct`` runs).  Rows, each the median of ``--runs``
runs after a warm-up:

* one photo of the collection (no fit: it runs from three photos on);
* six photos with the collection fit;
* six photos without it (the networks alone): the difference is the fit's share.

Targets (issue 24): six photos <= 1.5 s, and at most 10x one photo.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_bench_user_"))
ROOT = Path(__file__).resolve().parents[1]

TARGET_SIX_S, TARGET_RATIO = 1.5, 10.0
STAGES = ("load photos", "detect", "model", "mesh", "scene build")


def write_collection(identity: int, folder: Path) -> list[str]:
    """Six photos of held-out identity ``identity`` as 128 px PNG files in ``folder``."""
    import cv2
    import numpy as np

    from lap_model.data.synthetic import SyntheticFaces

    faces = SyntheticFaces()
    coll = faces.render_collection(faces.heldout_index(identity), 6, 0.6, rng_or_seed=identity)
    paths = []
    for k, image in enumerate(coll.images):
        big = cv2.resize(np.asarray(image, np.float32), (128, 128), interpolation=cv2.INTER_CUBIC)
        path = folder / f"photo_{k}.png"
        cv2.imwrite(str(path), (np.clip(big, 0, 1)[..., ::-1] * 255).round().astype(np.uint8))
        paths.append(str(path))
    return paths


def timed_runs(request, runs: int) -> list[dict]:
    """``runs`` timed runs (after one warm-up) of compute + build in a fresh empty scene."""
    import bpy

    from lap_blender_addon import api

    out = []
    for i in range(runs + 1):
        bpy.ops.wm.read_homefile(use_empty=True)
        started = time.perf_counter()
        computed = api.compute(request)
        api.build(computed, bpy.context.scene)
        total = time.perf_counter() - started
        if i:
            out.append({**{s: computed.timings.get(s, 0.0) for s in STAGES}, "total": total})
    return out


def report(label: str, runs: list[dict]) -> float:
    median = {k: statistics.median(r[k] for r in runs) for k in (*STAGES, "total")}
    stages = ", ".join(f"{k} {1e3 * median[k]:.0f}" for k in STAGES)
    print(f"{label:44s} total {1e3 * median['total']:6.0f} ms (min {1e3 * min(r['total'] for r in runs):.0f})"
          f"  [{stages} ms]")
    return median["total"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--identity", type=int, default=40)
    args = parser.parse_args(argv)
    import bpy  # noqa: F401  (the Blender process the add-on runs in)
    import torch

    from lap_blender_addon import api
    from lap_model.config import CollectionFitConfig

    photos = write_collection(args.identity, Path(tempfile.mkdtemp(prefix="lap_six_")))
    api.get_model(None, "cpu")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, {torch.get_num_threads()} torch "
          f"threads; the fit: {CollectionFitConfig()}")
    one = report("one photo", timed_runs(api.Request(photos=(photos[0],)), args.runs))
    six_photos = api.Request(photos=tuple(photos))
    six = report("six photos, with the collection fit", timed_runs(six_photos, args.runs))
    report("six photos, no collection fit",
           timed_runs(api.request_of(photos, collection_fit=False), args.runs))
    verdict = "met" if six <= TARGET_SIX_S and six <= TARGET_RATIO * one else "MISSED"
    print(f"six photos / one photo = {six / one:.1f}x; targets <= {TARGET_SIX_S} s and "
          f"<= {TARGET_RATIO:.0f}x: {verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

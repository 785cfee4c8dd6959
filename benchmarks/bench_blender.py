"""Photos -> finished Blender scene: seconds per stage and peak memory, in the Blender (bpy) process.

    OMP_NUM_THREADS=2 python benchmarks/bench_blender.py [--photo PATH] [--resolution 128] [--runs 5]
        [--weights FILE] [--json OUT]

One photo (default: scikit-image's astronaut) at 128 px through the add-on's own path (api.compute +
api.build, what ``lap.reconstruct`` runs): load, detect, model, mesh, scene build, each the median of
``--runs`` runs after one warm-up, with the model already loaded (its load is reported apart).  Peak
memory is the process's ru_maxrss (bpy + torch + model + scene).  Targets: <= 1 s per photo once the
model is loaded, <= 1.5 GB peak.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_bench_user_"))
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

STAGES = ("load photos", "detect", "model", "mesh", "scene build")
TARGET_SECONDS, TARGET_PEAK_GB = 1.0, 1.5


def _weights(path: str | None) -> tuple[str | None, str]:
    """The weights to time: the given file, the shipped model, or (none shipped yet) a random init."""
    from lap_model.errors import WeightsError
    from lap_model.reconstruct import load_model

    if path:
        return path, "given file"
    try:
        load_model()
        return None, "shipped"
    except WeightsError:
        import torch

        from lap_model.config import ModelConfig, to_dict
        from lap_model.model import LAPModel
        from lap_model.weights import save_model_file

        torch.manual_seed(0)
        out = Path(tempfile.mkdtemp()) / "random_init.safetensors"
        cfg = ModelConfig()
        save_model_file(
            out, LAPModel(cfg).state_dict(), to_dict(cfg), recipe={"kind": "benchmark random init"}
        )
        return str(out), "random init (no shipped weights yet; same architecture)"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--photo", help="a photo (default: skimage's astronaut)")
    p.add_argument("--resolution", type=int, default=128, choices=(64, 128, 256))
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--weights")
    p.add_argument("--json", help="also write the numbers here")
    args = p.parse_args(argv)

    t0 = time.perf_counter()
    import bpy

    import_bpy = time.perf_counter() - t0
    from lap_blender_addon import api

    photo = args.photo
    if photo is None:
        import cv2
        from skimage import data

        photo = str(Path(tempfile.mkdtemp()) / "astronaut.png")
        cv2.imwrite(photo, data.astronaut()[..., ::-1].copy())
    weights, weights_kind = _weights(args.weights)

    import torch

    t = time.perf_counter()
    api.get_model(weights, "cpu")
    load_model = time.perf_counter() - t

    request = api.Request(photos=(photo,), resolution=args.resolution, weights_path=weights)
    runs = []
    for i in range(args.runs + 1):  # the first run warms up caches (Haar cascade, allocator)
        bpy.ops.wm.read_homefile(use_empty=True)
        t = time.perf_counter()
        computed = api.compute(request)
        api.build(computed, bpy.context.scene)
        total = time.perf_counter() - t
        if i:
            runs.append({**{s: computed.timings[s] for s in STAGES}, "total": total})
    median = {k: statistics.median(r[k] for r in runs) for k in (*STAGES, "total")}
    peak_gb = (
        resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * (1 if sys.platform == "darwin" else 1024) / 1e9
    )
    mesh = computed.mesh
    result = {
        "photo": photo,
        "resolution": args.resolution,
        "runs": args.runs,
        "weights": weights_kind,
        "torch_threads": torch.get_num_threads(),
        "import_bpy_s": import_bpy,
        "load_model_s": load_model,
        "median_s": median,
        "peak_rss_gb": peak_gb,
        "vertices": int(len(mesh.vertices)),
        "targets": {"total_s": TARGET_SECONDS, "peak_gb": TARGET_PEAK_GB},
        "meets_targets": median["total"] <= TARGET_SECONDS and peak_gb <= TARGET_PEAK_GB,
    }
    print(
        f"LAP Face in Blender {bpy.app.version_string}: one photo at {args.resolution} px, {weights_kind}, "
        f"{torch.get_num_threads()} torch threads"
    )
    print(f"  import bpy {import_bpy:.2f} s, load model {load_model:.2f} s (once per session)")
    for k in (*STAGES, "total"):
        print(f"  {k:<12} {median[k] * 1000:8.1f} ms  (median of {args.runs})")
    print(f"  peak memory {peak_gb:.2f} GB (ru_maxrss); mesh {len(mesh.vertices)} vertices")
    verdict = "met" if result["meets_targets"] else "MISSED"
    print(f"  targets: <= {TARGET_SECONDS} s, <= {TARGET_PEAK_GB} GB: {verdict}")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Benchmark the photos -> face asset path: detection, model and mesh time, and peak memory.

    OMP_NUM_THREADS=1 python benchmarks/bench_reconstruct.py            # full table
    OMP_NUM_THREADS=1 python benchmarks/bench_reconstruct.py --quick    # default width only, 1 repeat

Each configuration (network width x resolution x photos per collection) runs in its own
subprocess, so its peak resident memory (``ru_maxrss``, which counts torch's allocations that
tracemalloc cannot see) is its own.  Weights are the seeded initialisation of the architecture: the
cost of a forward pass does not depend on trained values (the rasteriser's cost depends on depth
roughness, and an untrained depth is rougher than a trained one, so the renderer time is, if
anything, pessimistic).

Photos: scikit-image's astronaut (NASA, public domain) and matplotlib's grace_hopper.jpg (US Navy,
public domain), plus mirrored and re-exposed copies to make a collection of 6.

Per-subject refinement on held-out synthetic identities (needs trained weights):

    OMP_NUM_THREADS=1 python benchmarks/bench_reconstruct.py --refine-eval run/model.safetensors \\
        --identities 8 --photos 4 --steps 10 30

Targets (docs/reconstruct.md): one photo to mesh arrays at 128 px <= 0.3 s; mesh arrays at 256 px
<= 30 ms; a folder of single photos >= 3 photos/s.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from a checkout, installed or not
    sys.path.insert(0, str(REPO))
WIDTHS = {
    "default": {},  # NetworkConfig defaults: nf=16, zdim=128, agg_channels=128
    "official": {"nf": 64, "zdim": 512, "agg_channels": 512},  # the official LAP code's width
}


# ---------------------------------------------------------------------------------------------------
# Child: one configuration


def _photos(n: int):
    import numpy as np
    from matplotlib import cbook
    from skimage import data

    from lap_model.photos import load_photo

    astronaut = load_photo(data.astronaut())
    hopper = load_photo(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False))
    pool = [
        astronaut,
        hopper,
        astronaut[:, ::-1],
        hopper[:, ::-1],
        astronaut**1.3,
        np.clip(hopper * 1.2, 0, 1),
    ]
    return [np.ascontiguousarray(p) for p in pool[:n]]


def _model(width: str):
    import torch

    from lap_model.config import ModelConfig, NetworkConfig
    from lap_model.model import LAPModel
    from lap_model.reconstruct import wrap_model

    torch.manual_seed(0)
    net = LAPModel(ModelConfig(network=NetworkConfig(**WIDTHS[width])))
    params = sum(p.numel() for p in net.parameters())
    return wrap_model(net, model_id=f"bench-{width}"), params


def _time(fn, repeats: int) -> tuple[float, float, object]:
    """Best wall time, best CPU time of this process, and the last value.  On a shared machine the
    CPU time (one thread) is the closer estimate of what an idle machine's wall time would be."""
    best_wall, best_cpu, value = float("inf"), float("inf"), None
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        value = fn()
        best_wall = min(best_wall, time.perf_counter() - wall)
        best_cpu = min(best_cpu, time.process_time() - cpu)
    return best_wall, best_cpu, value


def child_config(width: str, resolution: int, n: int, repeats: int) -> dict:
    import torch

    from lap_model.mesh import depth_to_mesh
    from lap_model.reconstruct import convert, predict, prepare, prepare_photo

    rss_imports = _rss_mb()
    loaded, params = _model(width)
    photos = _photos(n)
    detect_s, detect_cpu, prepared = _time(
        lambda: [prepare_photo(p, resolution, index=i) for i, p in enumerate(photos)], repeats
    )
    tensor = prepare(prepared, loaded).tensor
    predict(loaded, tensor, 0, resolution)  # warm-up: first-call allocations
    model_s, model_cpu, out = _time(lambda: predict(loaded, tensor, 0, resolution), repeats)
    convert_s, convert_cpu, rec = _time(lambda: convert(out, prepared, 0, resolution, loaded), repeats)
    mesh_s, mesh_cpu, mesh = _time(lambda: depth_to_mesh(rec.depth, rec.fov_deg), max(repeats, 5))
    return {
        "width": width, "params_m": params / 1e6, "resolution": resolution, "n": n,
        "threads": torch.get_num_threads(),
        "detect_per_photo_s": detect_s / n, "model_s": model_s, "convert_s": convert_s, "mesh_s": mesh_s,
        "photo_to_mesh_s": detect_s / n + model_s + convert_s + mesh_s,
        "detect_per_photo_cpu_s": detect_cpu / n, "model_cpu_s": model_cpu, "mesh_cpu_s": mesh_cpu,
        "photo_to_mesh_cpu_s": detect_cpu / n + model_cpu + convert_cpu + mesh_cpu,
        "vertices": len(mesh.vertices), "rss_after_imports_mb": rss_imports, "peak_rss_mb": _rss_mb(),
    }  # fmt: skip


def child_folder(width: str, resolution: int, count: int) -> dict:
    """A folder of single photos, each its own collection, written as assets: photos per second."""
    from PIL import Image

    from lap_model.export import write_asset
    from lap_model.reconstruct import reconstruct

    loaded, _ = _model(width)
    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for i, photo in enumerate((_photos(6) * count)[:count]):
            paths.append(Path(tmp) / f"photo{i}.jpg")
            Image.fromarray((photo * 255).astype("uint8")).save(paths[-1], quality=92)
        reconstruct(paths[0], resolution=resolution, model=loaded)  # warm-up
        start, start_cpu = time.perf_counter(), time.process_time()
        for path in paths:
            rec = reconstruct(path, resolution=resolution, model=loaded)
            write_asset(rec, Path(tmp) / "out" / path.stem)
        elapsed, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    return {
        "width": width, "resolution": resolution, "photos": count, "seconds": elapsed, "cpu_seconds": cpu,
        "photos_per_s": count / elapsed, "photos_per_cpu_s": count / cpu, "peak_rss_mb": _rss_mb(),
    }  # fmt: skip


def refine_eval(
    weights: str, identities: int, photos: int, steps: list[int], difficulty: float, lr: float
) -> dict:
    """SIDE and MAD of the view depth on held-out synthetic identities, before and after per-subject
    refinement of K steps (Unsup3D's protocol: masks eroded by one pixel, SIDE in units of 1e-2)."""
    import numpy as np
    import torch

    from lap_model.config import SyntheticConfig
    from lap_model.data.synthetic import SyntheticFaces
    from lap_model.metrics import SIDE_TABLE_UNIT, evaluation_mask, mad, side
    from lap_model.reconstruct import load_model, reconstruct_all

    loaded = load_model(weights)
    faces = SyntheticFaces(SyntheticConfig(image_size=64), seed=0)
    results = {k: {"side": [], "mad": [], "seconds": 0.0} for k in [0, *steps]}
    for i in range(identities):
        collection = faces.render_collection(faces.heldout_index(i), photos, difficulty=difficulty)
        for k in results:
            start = time.perf_counter()
            recs = reconstruct_all(list(collection.images), resolution=64, detect=False, refine_steps=k,
                                   model=loaded, refine_lr=lr)  # fmt: skip
            results[k]["seconds"] += time.perf_counter() - start
            for rec, gt in zip(recs, collection.depth_view, strict=True):
                gt_t = torch.from_numpy(gt)[None]
                face = np.isfinite(rec.depth_view)  # the face in the view (NaN elsewhere)
                pred = torch.from_numpy(np.where(face, rec.depth_view, 1.0))[None]
                mask = evaluation_mask(gt_t, torch.from_numpy(face)[None])
                if mask.sum() == 0:
                    continue
                results[k]["side"].append(float(side(pred, gt_t, mask)) / SIDE_TABLE_UNIT)
                results[k]["mad"].append(float(mad(pred, gt_t, mask, rec.fov_deg)))
    summary = {
        k: {"side_1e-2": float(np.mean(v["side"])), "mad_deg": float(np.mean(v["mad"])),
            "seconds_per_collection": v["seconds"] / identities, "targets": len(v["side"])}
        for k, v in results.items()
    }  # fmt: skip
    return {"weights": weights, "identities": identities, "photos": photos, "difficulty": difficulty,
            "lr": lr, "by_steps": summary}  # fmt: skip


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux reports KiB


# ---------------------------------------------------------------------------------------------------
# Parent: one subprocess per configuration


def _run_child(args: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run(
        [sys.executable, __file__, "--child", *args], capture_output=True, text=True, env=env
    )
    if done.returncode != 0:
        raise SystemExit(f"benchmark child {args} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _print_table(rows: list[dict]) -> None:
    print("| width | params | R | N | detect/photo | model | convert | mesh | photo->mesh (CPU) | peak RSS |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['width']} | {r['params_m']:.1f} M | {r['resolution']} | {r['n']} | "
            f"{r['detect_per_photo_s'] * 1e3:.0f} ms | {r['model_s'] * 1e3:.0f} ms | "
            f"{r['convert_s'] * 1e3:.1f} ms | {r['mesh_s'] * 1e3:.1f} ms | "
            f"{r['photo_to_mesh_s']:.3f} s ({r['photo_to_mesh_cpu_s']:.3f} s) | "
            f"{r['peak_rss_mb']:.0f} MB |"
        )


def _targets(rows: list[dict], folder: dict) -> list[str]:
    pick = {(r["width"], r["resolution"], r["n"]): r for r in rows}
    lines = []
    one = pick.get(("default", 128, 1))
    if one:
        verdict = "MET" if one["photo_to_mesh_s"] <= 0.3 else "MISSED"
        lines.append(f"one photo -> mesh arrays at 128: {one['photo_to_mesh_s']:.3f} s wall, "
                     f"{one['photo_to_mesh_cpu_s']:.3f} s CPU (target <= 0.3 s) {verdict}")  # fmt: skip
    big = pick.get(("default", 256, 1))
    if big:
        verdict = "MET" if big["mesh_s"] <= 0.03 else "MISSED"
        wall_ms, cpu_ms = big["mesh_s"] * 1e3, big["mesh_cpu_s"] * 1e3
        lines.append(f"mesh arrays at 256: {wall_ms:.1f} ms wall, {cpu_ms:.1f} ms CPU (<= 30 ms) {verdict}")
    verdict = "MET" if folder["photos_per_s"] >= 3 else "MISSED"
    rate, cpu_rate = folder["photos_per_s"], folder["photos_per_cpu_s"]
    lines.append(f"folder of single photos at {folder['resolution']} (assets written): {rate:.2f} "
                 f"photos/s wall, {cpu_rate:.2f} per CPU second (target >= 3) {verdict}")  # fmt: skip
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    parser.add_argument("--quick", action="store_true", help="default width only, one repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path, help="also write the rows here")
    parser.add_argument("--refine-eval", metavar="WEIGHTS", help="measure per-subject refinement instead")
    parser.add_argument("--identities", type=int, default=8, help="held-out identities (--refine-eval)")
    parser.add_argument("--photos", type=int, default=4, help="photos per collection (--refine-eval)")
    parser.add_argument(
        "--steps", type=int, nargs="+", default=[10, 30], help="refinement steps (--refine-eval)"
    )
    parser.add_argument("--difficulty", type=float, default=0.5, help="synthetic difficulty (--refine-eval)")
    parser.add_argument("--lr", type=float, default=1e-4, help="refinement learning rate (--refine-eval)")
    args = parser.parse_args()
    if args.refine_eval:
        result = refine_eval(
            args.refine_eval, args.identities, args.photos, args.steps, args.difficulty, args.lr
        )
        print("| refine steps | SIDE (x1e-2) | MAD (deg) | s per collection |")
        print("|---|---|---|---|")
        for k, v in result["by_steps"].items():
            print(f"| {k} | {v['side_1e-2']:.3f} | {v['mad_deg']:.2f} | {v['seconds_per_collection']:.1f} |")
        if args.json:
            args.json.write_text(json.dumps(result, indent=2))
        return
    if args.child:
        kind, *rest = args.child
        if kind == "config":
            result = child_config(rest[0], int(rest[1]), int(rest[2]), int(rest[3]))
        else:
            result = child_folder(rest[0], int(rest[1]), int(rest[2]))
        print(json.dumps(result))
        return

    repeats = 1 if args.quick else args.repeats
    widths = ["default"] if args.quick else list(WIDTHS)
    rows = []
    for width in widths:
        for resolution in (64, 128, 256):
            for n in (1, 6):
                reps = repeats if width == "default" else 1  # the official width takes seconds a pass
                rows.append(_run_child(["config", width, str(resolution), str(n), str(reps)]))
                print(f"  done {width} R={resolution} N={n}", file=sys.stderr)
    folder = _run_child(["folder", "default", "128", "12"])
    print(f"threads: {rows[0]['threads']} (OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}); "
          f"RSS after imports: {rows[0]['rss_after_imports_mb']:.0f} MB; load average at the end: "
          f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")  # fmt: skip
    _print_table(rows)
    print()
    for line in _targets(rows, folder):
        print(line)
    if args.json:
        args.json.write_text(json.dumps({"configs": rows, "folder": folder}, indent=2))


if __name__ == "__main__":
    main()

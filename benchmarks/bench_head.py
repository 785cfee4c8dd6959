"""Speed of the full head (lap_model.head) beside the face relief, per person, 2 threads.

    python benchmarks/bench_head.py [--repeat 7] [--texture-size 1024]

Each sample photo is reconstructed once (``lap_model.reconstruct``, 128 px, the shipped model; its
time is printed as the face relief's), then, on that reconstruction, the median and minimum of
``--repeat`` runs of: the face relief's mesh (``lap_model.mesh.face_mesh``, what the add-on builds for
``asset="face"``), and the head (``lap_model.head.build.build_head``): its fit (similarity, identity,
expression, depth, Laplacian residual) and its bake into the ``--texture-size`` atlas.  The one-time
costs of a process (reading the template, the texel map of the atlas, the Laplacian factor) are
printed apart.  Target (issue 21): the head <= 0.5 s a person beyond the face relief.  The machine's
load average is printed: on a shared machine, read the minimum.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PHOTOS = ("samples/astronaut.png", "samples/grace_hopper.jpg")


def timed(fn, repeat: int) -> tuple[float, float, object]:
    times, out = [], None
    for _ in range(repeat):
        started = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - started)
    return float(np.median(times)), float(np.min(times)), out


def one_time_costs(texture_size: int) -> dict[str, float]:
    from lap_model.head import bake, deform, template

    costs, baked = {}, bake.bake_size(texture_size, 512)  # the shipped photo texture is 512 px
    for name, fn in (("read template", template.load_template),
                     (f"texel map ({baked} px)", lambda: bake.face_texels(baked)),
                     ("Laplacian factor",
                      lambda: deform.laplacian_factor(deform.DeformOptions()))):  # fmt: skip
        started = time.perf_counter()
        fn()
        costs[name] = time.perf_counter() - started
    return costs


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--texture-size", type=int, default=1024)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    import cv2
    import torch

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    from lap_model.head.build import build_head
    from lap_model.mesh import face_mesh
    from lap_model.reconstruct import load_model, reconstruct

    model = load_model()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores, {args.threads} threads")
    costs = one_time_costs(args.texture_size)
    print("once per process: " + ", ".join(f"{k} {v:.2f} s" for k, v in costs.items()))
    columns = ("relief mesh", "head fit", "head bake", "head", "head CPU")
    print(f"{'photo':<22}{'reconstruct':>12}" + "".join(f"{c:>16}" for c in columns))
    for photo in PHOTOS:
        started = time.perf_counter()
        rec = reconstruct([str(ROOT / photo)], resolution=128, model=model)
        relief_total = time.perf_counter() - started
        relief = lambda r=rec: face_mesh(r.depth, r.fov_deg, r.face_mask)  # noqa: E731
        mesh_med, mesh_min, mesh = timed(relief, args.repeat)
        runs, cpu = [], []
        for _ in range(args.repeat):
            started = time.process_time()
            runs.append(build_head(rec, mesh.scale, texture_size=args.texture_size))
            cpu.append(time.process_time() - started)
        stat = {k: (np.median([r.timings[k] for r in runs]), np.min([r.timings[k] for r in runs]))
                for k in ("head fit", "head bake", "head")}  # fmt: skip
        cells = [f"{mesh_med:.3f} ({mesh_min:.3f})"] + [f"{a:.3f} ({b:.3f})" for a, b in stat.values()]
        cells.append(f"{np.median(cpu):.3f}")
        print(f"{Path(photo).name:<22}{relief_total:>11.2f}s" + "".join(f"{c:>16}" for c in cells))
    print("seconds, median (minimum) of the repeats; reconstruct: one run, the face relief's forward pass;")
    print("head CPU: the process's CPU seconds per head (both threads), median")


if __name__ == "__main__":
    main()

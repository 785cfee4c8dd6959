"""Memory over many reconstructions in one Blender (bpy) process: the scene built and removed N times.

    OMP_NUM_THREADS=2 python benchmarks/bench_memory.py [--iterations 1000] [--photo PATH ...]
        [--modes remove,homefile,objects] [--weights FILE] [--json OUT]

Each mode runs in its own process (so that one cannot inherit another's memory), with the add-on
enabled as Blender enables it.  The model runs once per distinct photo (default: scikit-image's
astronaut and matplotlib's Grace Hopper, each also mirrored: four photos); then every iteration, cycling
through those photos, repeats

* the mesh arrays (``api.assemble``),
* the scene build (``api.build``: images, material, mesh, sun, world, camera, the collection),
* and its removal, by the mode:
  - ``remove``: the add-on's ``scene.remove_reconstruction`` (what an artist's "remove" should do);
  - ``homefile``: a fresh empty file (``wm.read_homefile``), what the batch does for each person;
  - ``objects``: the baseline, the collection and its objects deleted (the outliner's Delete
    Hierarchy), which leaves the meshes, material, images, lights, cameras and world as orphans.

It reports, after 10, 100 and N iterations, the resident memory (VmRSS) and its peak since the loop
began (VmHWM, reset by /proc/self/clear_refs once the models have run), the datablocks ``bpy.data``
holds and Python's object count.  Target: the figure after N at most 10 % above the one after 100.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINTS = (10, 100, 1000)
MODES = ("remove", "homefile", "objects")
TARGET_GROWTH = 0.10  # after N at most 10 % above after 100
REPEATED = "the mesh arrays (api.assemble), the scene build (api.build) and its removal"


def proc_status() -> dict[str, float]:
    """VmRSS and VmHWM of this process in MB (Linux)."""
    out = {}
    with open("/proc/self/status") as fh:
        for line in fh:
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(value.split()[0]) / 1024.0
    return out


def reset_peak() -> bool:
    """Reset VmHWM to the current RSS (Linux >= 4.0); False where the kernel refuses."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def datablock_counts() -> dict[str, int]:
    """How many datablocks of each kind ``bpy.data`` holds (kinds with none left out)."""
    import bpy

    out = {}
    for name in dir(bpy.data):
        value = getattr(bpy.data, name, None)
        if isinstance(value, bpy.types.bpy_prop_collection) and len(value):
            out[name] = len(value)
    return out


def default_photos(folder: Path) -> list[str]:
    """Two public-domain portraits (NASA's astronaut, the US Navy's Grace Hopper), each also mirrored."""
    import cv2
    from matplotlib import cbook
    from skimage import data

    hopper = cv2.imread(str(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)))
    paths = []
    for name, bgr in (("astronaut", data.astronaut()[..., ::-1]), ("grace_hopper", hopper)):
        for suffix, img in (("", bgr), ("_mirrored", bgr[:, ::-1])):
            path = folder / f"{name}{suffix}.png"
            cv2.imwrite(str(path), img.copy())
            paths.append(str(path))
    return paths


def _enable_addon():
    import bpy  # noqa: F401, I001  (first: it puts addon_utils on sys.path)
    import addon_utils

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    if addon_utils.enable("lap_blender_addon", default_set=True, handle_error=None) is None:
        raise SystemExit("the add-on failed to enable")


def _remove(mode: str, coll) -> None:
    import bpy

    from lap_blender_addon import scene as scene_mod

    if mode == "remove":
        scene_mod.remove_reconstruction(coll)
    elif mode == "homefile":
        bpy.ops.wm.read_homefile(use_empty=True)
    else:  # the baseline: the collection and its objects, the rest left as orphans
        for obj in list(coll.objects):
            bpy.data.objects.remove(obj)
        bpy.data.collections.remove(coll)


def _sample(i: int, started: float, seconds: list[float]) -> dict:
    import gc
    import statistics

    gc.collect()
    return {
        "iteration": i,
        **proc_status(),
        "datablocks": datablock_counts(),
        "python_objects": len(gc.get_objects()),
        "elapsed_s": time.perf_counter() - started,
        "median_iteration_ms": 1000.0 * statistics.median(seconds),
    }


def _computed_once(photos: list[str], weights: str | None) -> list:
    """The model's results, once per photo (the add-on's own ``api.compute``)."""
    from lap_blender_addon import api

    return [api.compute(api.Request(photos=(p,), weights_path=weights)) for p in photos]


def run_mode(mode: str, iterations: int, photos: list[str], weights: str | None) -> dict:
    """This process: the models once, then ``iterations`` builds and removals; the samples."""
    import bpy

    from lap_blender_addon import api

    _enable_addon()
    computed = _computed_once(photos, weights)
    bpy.ops.wm.read_homefile(use_empty=True)
    reset = reset_peak()
    checkpoints = sorted({c for c in CHECKPOINTS if c < iterations} | {iterations})
    samples, seconds, started = [_sample(0, time.perf_counter(), [0.0])], [], time.perf_counter()
    for i in range(1, iterations + 1):
        t = time.perf_counter()
        done = computed[(i - 1) % len(computed)]
        again = api.assemble(done.reconstruction, done.request)
        coll = api.build(again, bpy.context.scene)
        _remove(mode, coll)
        seconds.append(time.perf_counter() - t)
        if i in checkpoints:
            samples.append(_sample(i, started, seconds))
    return {"mode": mode, "iterations": iterations, "photos": photos, "peak_reset": reset, "samples": samples}


def _child(args) -> int:
    result = run_mode(args.child, args.iterations, args.photo, args.weights)
    Path(args.child_out).write_text(json.dumps(result))
    return 0


def _spawn(mode: str, args, photos: list[str], folder: Path) -> dict:
    out = folder / f"{mode}.json"
    cmd = [
        sys.executable,
        __file__,
        "--child",
        mode,
        "--child-out",
        str(out),
        "--iterations",
        str(args.iterations),
        "--photo",
        *photos,
    ]
    if args.weights:
        cmd += ["--weights", args.weights]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    env.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_bench_user_"))
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"mode {mode} failed:\n{done.stderr[-3000:]}")
    return json.loads(out.read_text())


def growth(samples: list[dict], key: str) -> float:
    """The figure after the last iteration over the one after 100 (or the first checkpoint), minus 1."""
    ref = next((s for s in samples if s["iteration"] == 100), samples[1])
    return samples[-1][key] / ref[key] - 1.0


def _report(result: dict) -> bool:
    samples = result["samples"]
    role = " (the baseline: orphans left behind)" if result["mode"] == "objects" else ""
    print(f"\nmode {result['mode']}{role}: {result['iterations']} iterations")
    print(
        f"  {'after':>6} {'VmRSS MB':>9} {'VmHWM MB':>9} {'datablocks':>10} {'py objects':>10} {'ms/iter':>8}"
    )
    for s in samples:
        blocks = sum(s["datablocks"].values())
        print(
            f"  {s['iteration']:>6} {s['VmRSS']:>9.1f} {s['VmHWM']:>9.1f} {blocks:>10} "
            f"{s['python_objects']:>10} {s['median_iteration_ms']:>8.1f}"
        )
    first, last = samples[0]["datablocks"], samples[-1]["datablocks"]
    changed = {
        k: (first.get(k, 0), last.get(k, 0)) for k in set(first) | set(last) if first.get(k) != last.get(k)
    }
    print(
        "  datablocks before -> after: "
        + (", ".join(f"{k} {a} -> {b}" for k, (a, b) in sorted(changed.items())) or "all counts as before")
    )
    rss, hwm = growth(samples, "VmRSS"), growth(samples, "VmHWM")
    met = max(rss, hwm) <= TARGET_GROWTH and not changed
    ref = 100 if result["iterations"] > 100 else samples[1]["iteration"]
    print(
        f"  after {result['iterations']} vs after {ref}: VmRSS {rss:+.1%}, VmHWM {hwm:+.1%} "
        f"(target <= +{TARGET_GROWTH:.0%}, no datablock left): {'met' if met else 'MISSED'}"
    )
    return met


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--iterations", type=int, default=1000)
    p.add_argument("--photo", nargs="+", help="photos (default: two portraits, each also mirrored)")
    p.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {', '.join(MODES)}")
    p.add_argument("--weights")
    p.add_argument("--json", help="also write every sample here")
    p.add_argument("--child", choices=MODES, help=argparse.SUPPRESS)
    p.add_argument("--child-out", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        return _child(args)
    folder = Path(tempfile.mkdtemp(prefix="lap_bench_memory_"))
    photos = args.photo or default_photos(folder)
    modes = [m for m in args.modes.split(",") if m]
    print(f"LAP Face memory: {args.iterations} reconstructions per mode, each mode in its own bpy process")
    print(f"  once per distinct photo ({len(photos)}): the model (api.compute)")
    print(f"  every iteration, cycling through the photos: {REPEATED}")
    results = [_spawn(mode, args, photos, folder) for mode in modes]
    verdicts = {r["mode"]: _report(r) for r in results}
    if not all(r["peak_reset"] for r in results):
        print("  note: VmHWM could not be reset; it includes the models' own peak")
    if args.json:
        Path(args.json).write_text(json.dumps({"results": results, "met": verdicts}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Photos -> finished Blender scene: seconds per stage and peak memory, in the Blender (bpy) process.

    OMP_NUM_THREADS=2 python benchmarks/bench_blender.py [--photo PATH] [--resolution 128] [--runs 5]
        [--weights FILE] [--json OUT] [--repeats N] [--baseline REV [--rounds 2]]

One photo (default: scikit-image's astronaut) at 128 px through the add-on's own path (api.compute +
api.build, what ``lap.reconstruct`` runs): load, detect, model, mesh, scene build, each the median of
``--runs`` runs after one warm-up, with the model already loaded (its load is reported apart).  Peak
memory is the process's ru_maxrss (bpy + torch + model + scene).  Targets: <= 1 s per photo once the
model is loaded, <= 1.5 GB peak.

``--repeats N`` then repeats the mesh and scene stages alone N times on the last model result (many
samples of the two short stages, steadier on a busy machine).

``--baseline REV`` times the code of git revision REV (its ``lap_model`` and ``lap_blender_addon``,
taken with ``git archive``) beside this checkout's in the same run: ``--rounds`` rounds, each one
process of REV then one of this checkout, the runs of all rounds pooled per side.  Each side also
digests what its last run built (the mesh's positions, faces, UVs and feather, every image's pixels,
the material's nodes and links, the sun, world and camera), and the two digests are compared.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_bench_user_"))
ROOT = Path(__file__).resolve().parents[1]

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


def _default_photo() -> str:
    import cv2
    from skimage import data

    photo = str(Path(tempfile.mkdtemp()) / "astronaut.png")
    cv2.imwrite(photo, data.astronaut()[..., ::-1].copy())
    return photo


def _hash(array) -> str:
    import numpy as np

    return hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest()[:16]


def _mesh_digest(me) -> dict[str, str]:
    import numpy as np

    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    corners = np.empty(len(me.loops), np.int32)
    me.loops.foreach_get("vertex_index", corners)
    starts = np.empty(len(me.polygons), np.int32)
    me.polygons.foreach_get("loop_start", starts)
    uv = np.empty(len(me.loops) * 2, np.float32)
    me.uv_layers[0].data.foreach_get("uv", uv)
    smooth = np.empty(len(me.polygons), bool)
    me.polygons.foreach_get("use_smooth", smooth)
    out = {"positions": _hash(co), "corners": _hash(corners), "loop starts": _hash(starts), "uvs": _hash(uv)}
    out["smooth"], out["edges"] = _hash(smooth), str(len(me.edges))
    for attr in me.attributes:
        if not attr.name.startswith(".") and attr.data_type == "FLOAT" and attr.domain == "POINT":
            values = np.empty(len(attr.data), np.float32)
            attr.data.foreach_get("value", values)
            out[f"attribute {attr.name}"] = _hash(values)
    return out


def _node_digest(tree) -> str:
    """Every node's type, name and unlinked input values, every link, every image node's image."""
    parts = []
    for n in sorted(tree.nodes, key=lambda n: n.name):
        values = [
            (s.identifier, list(s.default_value) if hasattr(s.default_value, "__len__") else s.default_value)
            for s in n.inputs
            if hasattr(s, "default_value") and not s.is_linked
        ]
        image = getattr(n, "image", None)
        parts.append((n.bl_idname, n.name, repr(values), image.name if image else None))
    parts += sorted(
        (lk.from_node.name, lk.from_socket.identifier, lk.to_node.name, lk.to_socket.identifier)
        for lk in tree.links
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:16]


def scene_digest(coll) -> dict[str, str]:
    """Short hashes of what one reconstruction built (equal digests: the same scene)."""
    import bpy
    import numpy as np

    from lap_blender_addon import keys
    from lap_blender_addon.scene import image_to_array

    face, sun, cam = coll[keys.FACE_OBJECT], coll[keys.SUN], coll[keys.CAMERA]
    out = {f"mesh {k}": v for k, v in _mesh_digest(face.data).items()}
    out["material"] = _node_digest(face.active_material.node_tree)
    out["world"] = _node_digest(coll[keys.WORLD].node_tree)
    for key in (keys.ALBEDO, keys.RERENDER, keys.PHOTO_CROP, keys.MASK_VIEW, keys.NORMAL_OBJECT):
        img = coll[key]
        out[f"image {key}"] = f"{_hash(image_to_array(img))} {img.colorspace_settings.name}"
    out["objects"] = _hash(np.array([np.array(o.matrix_world) for o in (face, sun, cam)], np.float32))
    out["sun, camera"] = repr(
        (round(sun.data.energy, 6), sun.data.angle, cam.data.angle, cam.data.clip_start)
    )
    scene = bpy.context.scene
    out["scene"] = repr(
        (getattr(scene.camera, "name", None), scene.render.resolution_x, scene.render.resolution_y)
    )
    return out


def repeat_mesh_and_scene(computed, repeats: int) -> list[dict]:
    """The mesh and scene stages alone, ``repeats`` times on one model result (each into a fresh file):
    many samples of the two short stages, which a busy machine's noise swamps in a handful of runs."""
    import bpy

    from lap_blender_addon import api

    rows = []
    for _ in range(repeats):
        bpy.ops.wm.read_homefile(use_empty=True)
        again = api.assemble(computed.reconstruction, computed.request)
        api.build(again, bpy.context.scene)
        rows.append({"mesh": again.timings["mesh"], "scene build": again.timings["scene build"]})
    return rows


def measure(photo: str, resolution: int, runs: int, weights: str | None, repeats: int = 0) -> dict:
    """This process: the model loaded once, then ``runs`` + 1 reconstructions into a fresh file each,
    then ``repeats`` more mesh and scene stages on the last model result."""
    t0 = time.perf_counter()
    import bpy

    import_bpy = time.perf_counter() - t0
    import torch

    from lap_blender_addon import api

    weights, weights_kind = _weights(weights)
    t = time.perf_counter()
    api.get_model(weights, "cpu")
    load_model = time.perf_counter() - t
    request = api.request_of((photo,), resolution=resolution, weights_path=weights)
    rows = []
    for i in range(runs + 1):  # the first run warms up caches (Haar cascade, allocator)
        bpy.ops.wm.read_homefile(use_empty=True)
        t = time.perf_counter()
        computed = api.compute(request)
        coll = api.build(computed, bpy.context.scene)
        total = time.perf_counter() - t
        if i:
            rows.append({**{s: computed.timings[s] for s in STAGES}, "total": total})
    peak_gb = (
        resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * (1 if sys.platform == "darwin" else 1024) / 1e9
    )
    return {
        "rows": rows,
        "weights": weights_kind,
        "torch_threads": torch.get_num_threads(),
        "import_bpy_s": import_bpy,
        "load_model_s": load_model,
        "peak_rss_gb": peak_gb,
        "vertices": int(len(computed.mesh.vertices)),
        "digest": scene_digest(coll),
        "blender": bpy.app.version_string,
        "repeated": repeat_mesh_and_scene(computed, repeats),
    }


def _repeated(results: list[dict]) -> dict[str, float]:
    """Medians of the repeated mesh and scene stages over every process of one side."""
    rows = [row for res in results for row in res["repeated"]]
    return {k: statistics.median(r[k] for r in rows) for k in ("mesh", "scene build")}


def medians(rows: list[dict]) -> dict[str, float]:
    return {k: statistics.median(r[k] for r in rows) for k in (*STAGES, "total")}


def _print_single(result: dict, args) -> None:
    median = medians(result["rows"])
    print(
        f"LAP Face in Blender {result['blender']}: one photo at {args.resolution} px, {result['weights']}, "
        f"{result['torch_threads']} torch threads"
    )
    print(
        f"  import bpy {result['import_bpy_s']:.2f} s, load model {result['load_model_s']:.2f} s"
        " (once per session)"
    )
    for k in (*STAGES, "total"):
        print(f"  {k:<12} {median[k] * 1000:8.1f} ms  (median of {len(result['rows'])})")
    if result["repeated"]:
        rep = _repeated([result])
        for k in ("mesh", "scene build"):
            alone = f"the stage alone, median of {len(result['repeated'])}"
            print(f"  {k:<12} {rep[k] * 1000:8.1f} ms  ({alone})")
    print(f"  peak memory {result['peak_rss_gb']:.2f} GB (ru_maxrss); mesh {result['vertices']} vertices")
    met = median["total"] <= TARGET_SECONDS and result["peak_rss_gb"] <= TARGET_PEAK_GB
    print(f"  targets: <= {TARGET_SECONDS} s, <= {TARGET_PEAK_GB} GB: {'met' if met else 'MISSED'}")


def _baseline_tree(rev: str) -> Path:
    """REV's lap_model and lap_blender_addon in a temporary folder (git archive: the repository stays
    untouched)."""
    folder = Path(tempfile.mkdtemp(prefix="lap_bench_baseline_"))
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "lap_model", "lap_blender_addon"],
        check=True,
        capture_output=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def _child_run(root: Path, args, photo: str, out: Path) -> dict:
    cmd = [
        sys.executable,
        __file__,
        "--child-root",
        str(root),
        "--child-out",
        str(out),
        "--photo",
        photo,
        "--resolution",
        str(args.resolution),
        "--runs",
        str(args.runs),
        "--repeats",
        str(args.repeats),
    ]
    if args.weights:
        cmd += ["--weights", args.weights]
    env = dict(os.environ, PYTHONPATH=str(root))  # the side's own lap_model and lap_blender_addon
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"the run under {root} failed:\n{done.stderr[-3000:]}")
    return json.loads(out.read_text())


def _side_by_side(args, photo: str) -> dict:
    tree, sides = _baseline_tree(args.baseline), {args.baseline: [], "this checkout": []}
    folder = Path(tempfile.mkdtemp(prefix="lap_bench_blender_"))
    for r in range(args.rounds):
        for label, root in ((args.baseline, tree), ("this checkout", ROOT)):
            sides[label].append(
                _child_run(root, args, photo, folder / f"{r}_{len(sides[label])}_{id(root)}.json")
            )
    print(
        f"LAP Face in Blender: one photo at {args.resolution} px, {sides['this checkout'][0]['weights']}; "
        f"{args.rounds} rounds of {args.runs} runs per side, alternating processes"
    )
    table = {
        label: medians([row for res in results for row in res["rows"]]) for label, results in sides.items()
    }
    print(f"  {'stage':<16} {args.baseline[:14]:>14} {'this checkout':>14}   (ms, medians of every run)")
    for k in (*STAGES, "total"):
        print(f"  {k:<16} {table[args.baseline][k] * 1000:14.1f} {table['this checkout'][k] * 1000:14.1f}")
    if args.repeats:
        rep = {label: _repeated(results) for label, results in sides.items()}
        n = args.repeats * args.rounds
        for k in ("mesh", "scene build"):
            label = f"{k} x{n}"
            print(
                f"  {label:<16} {rep[args.baseline][k] * 1000:14.1f} {rep['this checkout'][k] * 1000:14.1f}"
                "   (the stage alone, repeated on one model result)"
            )
    digests = [res["digest"] for results in sides.values() for res in results]
    differ = sorted({k for d in digests for k in d if d.get(k) != digests[0].get(k)})
    print(
        "  what was built: "
        + (
            "identical in every run of both sides (mesh, UVs, images, material, lights, camera)"
            if not differ
            else "DIFFERS in " + ", ".join(differ)
        )
    )
    return {"medians_s": table, "runs": sides, "differ": differ}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--photo", help="a photo (default: skimage's astronaut)")
    p.add_argument("--resolution", type=int, default=128, choices=(64, 128, 256))
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--weights")
    p.add_argument("--json", help="also write the numbers here")
    p.add_argument("--baseline", help="a git revision to time beside this checkout, in the same run")
    p.add_argument("--rounds", type=int, default=2, help="with --baseline: alternating processes per side")
    p.add_argument("--repeats", type=int, default=0, help="then the mesh and scene stages alone, this often")
    p.add_argument("--child-root", help=argparse.SUPPRESS)
    p.add_argument("--child-out", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    sys.path.insert(0, str(Path(args.child_root) if args.child_root else ROOT))
    photo = args.photo or _default_photo()
    if args.baseline:
        result = _side_by_side(args, photo)
    else:
        result = measure(photo, args.resolution, args.runs, args.weights, args.repeats)
        if args.child_out:
            Path(args.child_out).write_text(json.dumps(result))
            return 0
        _print_single(result, args)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Likeness of the full head beside the face relief: dlib's distance between the photo and Cycles renders
of each asset orbited 0 / 30 / 50 / 70 deg to each side, and the front render's SSIM against the photo
crop in the face region (the re-render check) and in its interior (no SSIM window crossing the face's
outline), both assets built from the same photo in the same run.

    python scripts/measure_head_likeness.py [--photo PATH ...] [--samples 16] [--size 512] [--json OUT]

Default photos: the two public-domain samples (samples/SOURCES.md).  dlib's "same person" is a
distance below 0.6 (lap_model.identity); "-" is a render where dlib finds no face.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_likeness_user_"))
ROOT = Path(__file__).resolve().parents[1]
YAWS = (0, 30, -30, 50, -50, 70, -70)
ASSETS = ("face", "head")


def measure(photo: str, asset: str, samples: int, size: int) -> dict:
    """{yaw: dlib distance or None} and the front render's SSIM against the crop, for one asset."""
    import bpy

    from lap_blender_addon import api, render_check
    from lap_model.identity import distance, face_descriptor
    from lap_model.photos import load_photo

    bpy.ops.wm.read_homefile(use_empty=True)
    coll, _ = api.reconstruct_photos([photo], scene=bpy.context.scene, resolution=128, asset=asset)
    reference = face_descriptor(load_photo(photo))
    distances = {}
    for yaw in YAWS:
        render, _ = render_check.render_collection(coll, samples=samples, size=size, yaw_deg=float(yaw))
        found = face_descriptor(render)
        distances[yaw] = None if found is None else float(distance(found, reference))
    check = render_check.check(coll, samples=samples)
    return {"distances": distances, "front_ssim": float(check.ssim_photo),
            "interior_ssim": interior_ssim(coll, check.render)}  # fmt: skip


def interior_ssim(coll, render) -> float:
    """The front render's SSIM against the crop over the face region less its outer ``SSIM_WINDOW // 2``
    pixels, where no SSIM window reaches past the face's outline into what each asset shows beyond it
    (the relief nothing, the head its skull and ears, the photo hair and background)."""
    from lap_blender_addon import keys
    from lap_blender_addon import scene as scene_mod
    from lap_blender_addon.image_metrics import erode, image_metrics
    from lap_model.metrics import SSIM_WINDOW

    photo = scene_mod.image_to_array(coll[keys.PHOTO_CROP])
    mask = erode(scene_mod.image_to_array(coll[keys.MASK_VIEW])[..., 0] > 0.5, 1 + SSIM_WINDOW // 2)
    return float(image_metrics(render, photo, mask)[0])


def summary(results: dict, asset: str) -> str:
    from lap_model.identity import SAME_PERSON

    parts = []
    for yaw in (0, 30, 50, 70):
        values = [r[asset]["distances"][y] for r in results.values() for y in {yaw, -yaw}]
        same = sum(d is not None and d < SAME_PERSON for d in values)
        parts.append(f"{yaw} deg {same}/{len(values)}")
    ssim = [r[asset]["front_ssim"] for r in results.values()]
    return f"{asset:5s} same person: " + ", ".join(parts) + f"; front SSIM {min(ssim):.3f}-{max(ssim):.3f}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--photo", action="append", help="a photo (repeatable; default: the samples)")
    parser.add_argument("--samples", type=int, default=16, help="Cycles samples")
    parser.add_argument("--size", type=int, default=512, help="render side in pixels")
    parser.add_argument("--json", help="also write the numbers here")
    args = parser.parse_args(argv)
    photos = args.photo or [str(ROOT / "samples" / n) for n in ("astronaut.png", "grace_hopper.jpg")]
    results = {}
    for photo in photos:
        results[photo] = {asset: measure(photo, asset, args.samples, args.size) for asset in ASSETS}
        for asset in ASSETS:
            row = results[photo][asset]
            cells = " ".join(f"{y:+d}:" + ("-" if d is None else f"{d:.2f}")
                             for y, d in row["distances"].items())  # fmt: skip
            print(f"{Path(photo).name:20s} {asset:5s} {cells}  front SSIM {row['front_ssim']:.3f}"
                  f" (interior {row['interior_ssim']:.3f})")
    for asset in ASSETS:
        print(summary(results, asset))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

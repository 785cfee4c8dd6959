"""Print the photo texture's numbers: the texture against the truth, the scene against the photo.

    python scripts/measure_texture.py                 # all (bpy, dlib-bin, face-recognition-models)
    python scripts/measure_texture.py --skip-blender  # only the held-out synthetic numbers (no bpy)

Re-runnable: it loads whatever model is shipped (or ``--weights``), so the numbers can be refreshed
when the model changes.  The reported held-out sets are collections 0-9, 20-39 and 40-59 (10-19 tuned
the blend): ``--first 20 --synthetic 20`` and so on, each with ``--json``; ``scripts/pool_heldout.py``
pools the files with bootstrap intervals.  Sections:

* **real photos** (samples/ and the copies inside scikit-image and matplotlib): the add-on builds the
  scene, Cycles renders it from the placed camera (the re-render check's Lambertian set-up) and the
  render is compared with the photo crop in the face region: SSIM (scikit-image, 7x7 window) and
  PSNR.  dlib's recogniser (128-d ResNet) is run on 512 px renders from the placed camera and turned
  30 deg to each side: does it find a face, and its distance to the original photo.
* **held-out synthetic collections** and **the ground-truth reference** of the same collections,
  side by side: :mod:`lap_model.texture_check` (texture PSNR against the true albedo, the left-out
  photo's SSIM from its predicted view, and the same two numbers from the ground truth).
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np

from lap_model.texture_check import masked_psnr, masked_ssim, reference_scores, synthetic_scores

ROOT = Path(__file__).resolve().parents[1]


def blender_section(photos: list[tuple[str, str]], samples: int, weights: str | None = None) -> None:
    """Build each photo's scene with the add-on (the model of ``weights``, None: the shipped one), render
    it with Cycles, compare and recognise."""
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_blender_"))
    import bpy

    from lap_blender_addon import api, render_check
    from lap_model.identity import SAME_PERSON, distance, face_descriptor
    from lap_model.photos import load_photo

    print(f"real photos: Cycles ({samples} spp) from the placed camera vs the photo crop, face region")
    for name, path in photos:
        bpy.ops.wm.read_homefile(use_empty=True)
        coll, computed = api.reconstruct_photos([path], scene=bpy.context.scene, resolution=128,
                                                weights_path=weights)  # fmt: skip
        rec = computed.reconstruction
        result = render_check.check(coll, samples=samples)
        mask = render_check.erode(rec.face_mask_view & rec.mask_view, 1)
        ssim, psnr = masked_ssim(result.render, rec.image, mask), masked_psnr(result.render, rec.image, mask)
        reference = face_descriptor(load_photo(path))
        found = []
        for yaw in (0.0, -30.0, 30.0):
            render, _ = render_check.render_collection(coll, samples=samples, size=512, yaw_deg=yaw)
            d = face_descriptor(render)
            found.append("no face" if d is None or reference is None else f"{distance(d, reference):.3f}")
        print(f"  {name}: SSIM {ssim:.3f} (target >= 0.85), PSNR {psnr:.2f} dB (target >= 26); "
              f"dlib distance front / -30 / +30 deg: {' / '.join(found)} (same person < {SAME_PERSON})")


def real_photos() -> list[tuple[str, str]]:
    """(name, path) of the real test photos: samples/ and the public-domain copies in packages."""
    import matplotlib.cbook
    import skimage.data
    from PIL import Image

    folder = Path(tempfile.mkdtemp(prefix="lap_measure_"))
    sk = folder / "skimage_astronaut.png"
    Image.fromarray(skimage.data.astronaut()).save(sk)
    with matplotlib.cbook.get_sample_data("grace_hopper.jpg") as f:
        mp = folder / "matplotlib_grace_hopper.jpg"
        mp.write_bytes(f.read())
    return [("samples/astronaut.png", str(ROOT / "samples/astronaut.png")),
            ("samples/grace_hopper.jpg", str(ROOT / "samples/grace_hopper.jpg")),
            ("skimage astronaut", str(sk)), ("matplotlib grace_hopper", str(mp))]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", default=None)
    parser.add_argument("--synthetic", type=int, default=10, help="held-out synthetic collections")
    parser.add_argument("--first", type=int, default=0,
                        help="first held-out collection (0-9, 20-39, 40-59 reported; 10-19 tuned)")
    parser.add_argument("--samples", type=int, default=64, help="Cycles samples per pixel")
    parser.add_argument("--skip-blender", action="store_true")
    parser.add_argument("--json", default=None, help="also write every per-collection score to this file")
    parser.add_argument("--geometry-factor", type=int, default=None,
                        help="the photo texture's geometry grid, times the crop's (default: the package's)")
    args = parser.parse_args(argv)
    if args.geometry_factor is not None:
        from lap_model import phototexture

        phototexture.GEOMETRY_FACTOR = args.geometry_factor
    import torch

    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "2")))
    from lap_model.reconstruct import load_model

    model = load_model(args.weights)
    print(f"model: {model.model_id} {model.version}")
    if not args.skip_blender:
        blender_section(real_photos(), args.samples, args.weights)
    syn = synthetic_scores(model, args.synthetic, 128, args.first)
    print(f"held-out synthetic ({args.synthetic} collections from {args.first} x 6 photos, difficulty 0.6, "
          "photo 0 left out):")
    print(f"  texture vs ground-truth albedo (per-channel gain), face: PSNR "
          f"{np.mean(syn['albedo_psnr']):.2f} dB (min {np.min(syn['albedo_psnr']):.2f})  target >= 25")
    print(f"  the same after the best small similarity onto the true frame (not the target's protocol): "
          f"{np.mean(syn['registered_psnr']):.2f} dB")
    print(f"  left-out photo rendered from its predicted view (placed by the collection fit): SSIM "
          f"{np.mean(syn['heldout_ssim']):.4f} (min {np.min(syn['heldout_ssim']):.3f})  target >= 0.75")
    print(f"    from the networks' view of it alone (before the fit placed it): SSIM "
          f"{np.mean(syn['heldout_network']):.3f}")
    print(f"    the placed view, scored outside the pixels an occluder covers in photo 0 (the generator's "
          f"ground truth; not the target's protocol): SSIM {np.mean(syn['heldout_unoccluded']):.3f} "
          f"(min {np.min(syn['heldout_unoccluded']):.3f})")
    print("    registered to the asset (view, light and tint fitted): SSIM "
          f"{np.mean(syn['heldout_registered']):.3f}")
    print(f"    on its own depth (the reconstruction with photo 0 as target, the texture from 1..5): SSIM "
          f"{np.mean(syn['own_ssim']):.3f}; registered {np.mean(syn['own_registered']):.3f} "
          f"(min {np.min(syn['own_registered']):.3f})")
    print(f"  the same render with the true albedo and light on the predicted depth and view: SSIM "
          f"{np.mean(syn['geometry_only']):.3f}")
    reference = reference_scores(args.synthetic, 128, args.first)
    print("  the ground-truth reference, same collections (the truth for every prediction, Lambertian):")
    print(f"    texture PSNR {np.mean(reference['albedo_psnr']):.2f} dB, left-out photo SSIM "
          f"{np.mean(reference['heldout_ssim']):.3f} (outside photo 0's occluders "
          f"{np.mean(reference['heldout_unoccluded']):.3f})")
    if args.json:
        write_scores(args.json, model, args.first, syn, reference)


def write_scores(path: str, model, first: int, synthetic: dict, reference: dict) -> None:
    """Every per-collection score of the synthetic section and its reference, as JSON."""
    import json

    collections = list(range(first, first + len(synthetic["albedo_psnr"])))
    data = {"model": f"{model.model_id} {model.version}", "collections": collections,
            "ours": {k: [round(float(v), 5) for v in vs] for k, vs in synthetic.items()},
            "reference": {k: [round(float(v), 5) for v in vs] for k, vs in reference.items()}}
    Path(path).write_text(json.dumps(data, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()

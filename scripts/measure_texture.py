"""Print every issue-10 target number (texture from the photos, scene matches the photo).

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
* **held-out synthetic collections** (``lap_model.data.synthetic``, difficulty 0.6, 6 photos): the
  texture made from photos 1..5 (photo 0 left out) against the ground-truth canonical albedo after
  a per-channel gain (PSNR in the face); photo 0 rendered from its own predicted view with that
  texture against photo 0 itself (SSIM in the face), and the same render with the true albedo and
  light on the predicted depth and view (what the predicted geometry alone allows).  Photo 0's
  predicted view is the one the collection fit places it at (its view, light and tint fitted to the
  face photos 1..5 shape, which it never shapes); the networks' view of it is printed beside.
* **the ground-truth reference** of the same collections, side by side: the same two numbers with the
  ground truth in place of every prediction (depth, view, light, albedo).  Photos 1..5 de-lit by their
  true Lambertian shading, unwrapped into the canonical frame through the true depth and view
  (``lap_model.renderer.unwrap_photo``) and fused by the product's own consensus vote
  (``phototexture.blend.consensus``); photo 0 rendered from the true albedo, depth, view and light.
  It is not an upper bound: a better fusion or a richer shading model can pass it.  What it leaves is
  what Lambertian de-lighting and a vote cannot remove (ambient occlusion, soft shadows and highlights
  that several photos share, camera noise) and, for the left-out photo, what a Lambertian render
  cannot show (its own highlights, cast shadows and occluders).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def masked_ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """scikit-image SSIM (7x7 uniform window), its map averaged over ``mask``."""
    from skimage.metrics import structural_similarity

    _, full = structural_similarity(a, b, win_size=7, channel_axis=2, data_range=1.0, full=True)
    return float(full.mean(-1)[mask].mean())


def masked_psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    mse = float(((a.astype(np.float64) - b) ** 2).mean(-1)[mask].mean())
    return 10 * np.log10(1.0 / max(mse, 1e-12))


def best_gain(estimate: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(3,) the per-channel gain that brings ``estimate`` closest to ``truth`` in ``mask`` (least squares)."""
    e, t = estimate[mask].astype(np.float64), truth[mask].astype(np.float64)
    return (e * t).sum(0) / np.maximum((e * e).sum(0), 1e-12)


def gain_psnr(estimate: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> float:
    """PSNR of ``estimate`` against ``truth`` in ``mask`` after the best per-channel gain."""
    e, t = estimate[mask].astype(np.float64), truth[mask].astype(np.float64)
    mse = float(((e * best_gain(estimate, truth, mask) - t) ** 2).mean())
    return 10 * np.log10(1.0 / max(mse, 1e-12))


def registered_psnr(estimate: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> float:
    """:func:`gain_psnr` after the best small similarity (scale 0.94-1.06 about the centre, shifts up
    to 1.5 texels, a grid search): how much of the error is where the texture's canonical frame sits
    against the true one (the target's pose) rather than its colours."""
    import cv2

    size = estimate.shape[0]
    best = gain_psnr(estimate, truth, mask)
    for scale in np.linspace(0.94, 1.06, 7):
        for dx in np.linspace(-1.5, 1.5, 7):
            for dy in np.linspace(-1.5, 1.5, 7):
                shift = (1 - scale) * size / 2
                m = np.float32([[scale, 0, shift + dx], [0, scale, shift + dy]])
                moved = cv2.warpAffine(estimate, m, (size, size), borderMode=cv2.BORDER_REPLICATE)
                best = max(best, gain_psnr(moved, truth, mask))
    return best


def synthetic_section(model, count: int, resolution: int, first: int = 0) -> dict:
    import cv2

    from lap_model.data.synthetic import SyntheticFaces
    from lap_model.phototexture import render_photo
    from lap_model.reconstruct import reconstruct

    faces = SyntheticFaces()
    keys = ("albedo_psnr", "registered_psnr", "heldout_ssim", "heldout_registered", "heldout_network",
            "heldout_unoccluded", "own_ssim", "own_registered", "geometry_only")
    scores = {key: [] for key in keys}
    for k in range(first, first + count):
        coll = faces.render_collection(faces.heldout_index(k), 6, 0.6, rng_or_seed=k)
        photos = [np.ascontiguousarray(img) for img in coll.images]
        rec = reconstruct(photos, target=1, resolution=resolution, detect=False, model=model,
                          texture_exclude=(0,))
        size = coll.canonical_albedo.shape[0]
        texture = cv2.resize(rec.texture, (size, size), interpolation=cv2.INTER_AREA)
        scores["albedo_psnr"].append(gain_psnr(texture, coll.canonical_albedo, coll.canonical_mask))
        scores["registered_psnr"].append(registered_psnr(texture, coll.canonical_albedo, coll.canonical_mask))
        truth = cv2.resize(coll.images[0], (resolution, resolution), interpolation=cv2.INTER_CUBIC)
        truth = np.clip(truth, 0, 1)
        mask = _at(coll.mask[0], resolution)
        clear = mask & ~_at(coll.occluded[0], resolution)  # diagnostic: the ground truth's occluders out
        _append(scores, ("heldout_ssim", "heldout_registered", "heldout_unoccluded"),
                left_out_ssims(rec, truth, mask, clear))
        networks = reconstruct(photos, target=1, resolution=resolution, detect=False, model=model,
                               texture="model", collection_fit=False)  # the networks' view of photo 0
        image, covered = render_from(rec, networks.views[0], networks.lights[0])
        scores["heldout_network"].append(masked_ssim(image, truth, mask & covered))
        own = reconstruct(photos, target=0, resolution=resolution, detect=False, model=model,
                          texture_exclude=(0,))  # photo 0's own depth, the texture from photos 1..5
        _append(scores, ("own_ssim", "own_registered"), left_out_ssims(own, truth, mask)[:2])
        size = rec.texture.shape[:2][::-1]
        true_albedo = cv2.resize(coll.canonical_albedo, size, interpolation=cv2.INTER_CUBIC)
        image, covered = render_photo(true_albedo, rec.texture_normal, rec.depth, rec.face_mask,
                                      _true_light(coll, 0), rec.views[0], rec.fov_deg, rec.rot_center_depth)
        scores["geometry_only"].append(masked_ssim(image, truth, mask & covered))
    return scores


def _at(mask: np.ndarray, resolution: int) -> np.ndarray:
    """A (S, S) bool mask at ``resolution`` (nearest)."""
    import cv2

    return cv2.resize(mask.astype(np.uint8), (resolution, resolution), interpolation=cv2.INTER_NEAREST) > 0


def _append(scores: dict, keys: tuple, values: tuple) -> None:
    for key, value in zip(keys, values, strict=True):
        scores[key].append(value)


def left_out_ssims(rec, truth: np.ndarray, mask: np.ndarray,
                   clear: np.ndarray | None = None) -> tuple[float, float, float]:  # fmt: skip
    """SSIM of photo 0 (``truth``, left out of ``rec``'s texture) against the texture rendered from its
    predicted view and light, then from the view, light and tint found by registering it to the asset
    (``register_photo``, from the predicted ones; the ground-truth ``mask`` only scores), then the
    first render again scored on ``clear`` (default ``mask``) instead."""
    from lap_model.reconstruct import register_photo, render_registered

    clear = mask if clear is None else clear
    image, covered = render_from(rec, rec.views[0], rec.lights[0])
    predicted = masked_ssim(image, truth, mask & covered)
    on_clear = masked_ssim(image, truth, clear & covered)
    image, covered = render_registered(rec, register_photo(rec, truth, rec.views[0], rec.lights[0]))
    return predicted, masked_ssim(image, truth, mask & covered), on_clear


def render_from(rec, view, light) -> tuple[np.ndarray, np.ndarray]:
    """(image, covered): ``rec``'s texture on its surface, seen from ``view`` under ``light``."""
    from lap_model.phototexture import render_photo

    return render_photo(rec.texture, rec.texture_normal, rec.depth, rec.face_mask, light, view, rec.fov_deg,
                        rec.rot_center_depth)  # fmt: skip


def _true_light(coll, i: int):
    from lap_model.results import Light

    lights = coll.lights
    direction = tuple(lights["direction"][i].tolist())
    return Light(float(lights["ambient"][i]), float(lights["diffuse"][i]), direction)


def reference_section(count: int, resolution: int, first: int = 0) -> dict:
    """The synthetic section's two numbers from the ground truth instead of the model (module docstring)."""
    from lap_model.data.synthetic import SyntheticFaces

    faces = SyntheticFaces()
    albedo_psnr, heldout_ssim, unoccluded = [], [], []
    for k in range(first, first + count):
        coll = faces.render_collection(faces.heldout_index(k), 6, 0.6, rng_or_seed=k)
        estimate, seen = _true_unwrapped_albedo(coll, range(1, len(coll)))
        albedo_psnr.append(gain_psnr(estimate, coll.canonical_albedo, coll.canonical_mask & seen))
        image, covered = _true_lambertian_render(coll, 0)
        up = lambda x: cv2_resize(x, resolution)  # noqa: E731
        mask = up((coll.mask[0] & covered).astype(np.float32)) > 0.5
        render, photo = np.clip(up(image), 0, 1), np.clip(up(coll.images[0]), 0, 1)
        heldout_ssim.append(masked_ssim(render, photo, mask))
        unoccluded.append(masked_ssim(render, photo, mask & ~_at(coll.occluded[0], resolution)))
    return {"albedo_psnr": albedo_psnr, "heldout_ssim": heldout_ssim, "heldout_unoccluded": unoccluded}


def cv2_resize(image: np.ndarray, size: int) -> np.ndarray:
    import cv2

    image = np.ascontiguousarray(image, dtype=np.float32)
    return cv2.resize(image, (size, size), interpolation=cv2.INTER_CUBIC)


def _true_view(coll, i: int):
    """(raw view (1, 6), renderer config) that make the renderer apply photo i's true pose in degrees
    and translation (the config's ranges set to 1)."""
    import torch

    from lap_model.config import RendererConfig

    cfg = RendererConfig().in_view_units()
    return torch.tensor([[*coll.poses[i], *coll.translations[i]]], dtype=torch.float32), cfg


def _true_shading(coll, i: int) -> np.ndarray:
    normals = np.nan_to_num(coll.normals[i])
    cosine = np.maximum(normals @ coll.lights["direction"][i], 0.0)
    return (coll.lights["ambient"][i] + coll.lights["diffuse"][i] * cosine).astype(np.float32)


def _true_depth(coll):
    import torch

    return torch.from_numpy(np.nan_to_num(coll.canonical_depth, nan=1.05).astype(np.float32))[None]


def _true_unwrapped_albedo(coll, photos) -> tuple[np.ndarray, np.ndarray]:
    """(albedo (S, S, 3), seen (S, S)): the photos de-lit by their true shading, unwrapped, equalised
    and fused with the product's own consensus vote (``blend.consensus``, then the mean)."""
    import torch

    from lap_model.phototexture import blend
    from lap_model.renderer import unwrap_photo

    colours, seen = [], []
    for i in photos:
        delit = coll.images[i] / np.maximum(_true_shading(coll, i), 0.05)[..., None]
        raw, cfg = _true_view(coll, i)
        image = torch.from_numpy(np.ascontiguousarray(delit.transpose(2, 0, 1), dtype=np.float32))[None]
        unwrapped, visible = unwrap_photo(image, _true_depth(coll), raw, cfg)
        colours.append(np.ascontiguousarray(unwrapped[0].permute(1, 2, 0).numpy()))
        seen.append(visible[0].numpy().astype(np.float32))
    colours = blend.equalise(colours, seen, 0)
    weights = [s * f for s, f in zip(seen, blend.consensus(colours, seen), strict=True)]
    total = np.sum(weights, axis=0)
    mean = np.sum([c * w[..., None] for c, w in zip(colours, weights, strict=True)], axis=0)
    return mean / np.maximum(total, 1e-6)[..., None], total > 0


def _true_lambertian_render(coll, i: int) -> tuple[np.ndarray, np.ndarray]:
    """(image (S, S, 3), covered (S, S)): the true albedo on the true depth, seen from photo i's true
    view and shaded by its true Lambertian light."""
    import torch

    from lap_model.renderer import warp_canonical

    raw, cfg = _true_view(coll, i)
    albedo = torch.from_numpy(np.ascontiguousarray(coll.canonical_albedo.transpose(2, 0, 1)))[None]
    image, covered, _ = warp_canonical(albedo, _true_depth(coll), raw, cfg)
    return image[0].permute(1, 2, 0).numpy() * _true_shading(coll, i)[..., None], covered[0].numpy()


def blender_section(photos: list[tuple[str, str]], samples: int) -> None:
    """Build each photo's scene with the add-on, render it with Cycles, compare and recognise."""
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_blender_"))
    import bpy

    from lap_blender_addon import api, render_check
    from lap_model.identity import SAME_PERSON, distance, face_descriptor
    from lap_model.photos import load_photo

    print(f"real photos: Cycles ({samples} spp) from the placed camera vs the photo crop, face region")
    for name, path in photos:
        bpy.ops.wm.read_homefile(use_empty=True)
        coll, computed = api.reconstruct_photos([path], scene=bpy.context.scene, resolution=128)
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
        blender_section(real_photos(), args.samples)
    syn = synthetic_section(model, args.synthetic, 128, args.first)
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
    reference = reference_section(args.synthetic, 128, args.first)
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

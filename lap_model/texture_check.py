"""The photo texture's scores on held-out synthetic collections, against the generator's ground truth.

An evaluation module (``scripts/measure_texture.py``, ``scripts/make_vote_figure.py`` and the research
scripts use it); the shipped runtime imports nothing from here.  For each collection (difficulty 0.6,
6 photos) :func:`synthetic_scores` makes the texture from photos 1..5 (photo 0 left out) and scores:

* the texture against the ground-truth canonical albedo after a per-channel gain (PSNR in the face);
* photo 0 rendered from its predicted view with that texture against photo 0 itself (SSIM in the
  face).  Photo 0's predicted view is the one the collection fit places it at (its view, light and
  tint fitted to the face photos 1..5 shape, which it never shapes); the networks' view of it is
  scored beside;
* the same render with the true albedo and light on the predicted depth and view (what the
  predicted geometry alone allows).

:func:`reference_scores` gives the same two numbers with the ground truth in place of every
prediction (depth, view, light, albedo): photos 1..5 de-lit by their true Lambertian shading,
unwrapped into the canonical frame through the true depth and view (``renderer.unwrap_photo``) and
fused by the product's own consensus vote (``phototexture.blend.consensus``); photo 0 rendered from
the true albedo, depth, view and light.  It is not an upper bound: a better fusion or a richer
shading model can pass it.  What it leaves is what Lambertian de-lighting and a vote cannot remove
(ambient occlusion, soft shadows and highlights that several photos share, camera noise) and, for
the left-out photo, what a Lambertian render cannot show (its own highlights, cast shadows and
occluders).
"""

from __future__ import annotations

import numpy as np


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


def synthetic_scores(model, count: int, resolution: int, first: int = 0) -> dict:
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
        mask = mask_at(coll.mask[0], resolution)
        clear = mask & ~mask_at(coll.occluded[0], resolution)  # diagnostic: the ground truth's occluders out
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


def mask_at(mask: np.ndarray, resolution: int) -> np.ndarray:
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


def reference_scores(count: int, resolution: int, first: int = 0) -> dict:
    """The synthetic section's two numbers from the ground truth instead of the model (module docstring)."""
    from lap_model.data.synthetic import SyntheticFaces

    faces = SyntheticFaces()
    albedo_psnr, heldout_ssim, unoccluded = [], [], []
    for k in range(first, first + count):
        coll = faces.render_collection(faces.heldout_index(k), 6, 0.6, rng_or_seed=k)
        estimate, seen = _true_unwrapped_albedo(coll, range(1, len(coll)))
        albedo_psnr.append(gain_psnr(estimate, coll.canonical_albedo, coll.canonical_mask & seen))
        image, covered = _true_lambertian_render(coll, 0)
        up = lambda x: resize_cubic(x, resolution)  # noqa: E731
        mask = up((coll.mask[0] & covered).astype(np.float32)) > 0.5
        render, photo = np.clip(up(image), 0, 1), np.clip(up(coll.images[0]), 0, 1)
        heldout_ssim.append(masked_ssim(render, photo, mask))
        unoccluded.append(masked_ssim(render, photo, mask & ~mask_at(coll.occluded[0], resolution)))
    return {"albedo_psnr": albedo_psnr, "heldout_ssim": heldout_ssim, "heldout_unoccluded": unoccluded}


def resize_cubic(image: np.ndarray, size: int) -> np.ndarray:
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

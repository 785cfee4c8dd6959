"""Why one photo's normals are worse on faces of another generator: errors per face region, the
residual's size beside the prior, and a residual that falls back to the prior where it is unsure.

    python research/region_errors.py runs/testset/ict_pathtraced runs/testset/synthetic_heldout \
        --model lap-default --json research/results/region_errors.json

For every target (one photo, its own MediaPipe landmarks), on the pixels every row covers (as
``lap-eval --compare``), rows:

* MediaPipe's face mesh alone; the landmark prior alone (its extension beyond the mesh included);
* the model's d_t in the target view (the product's one-photo depth);
* ablations of the residual on the prior, blended in the canonical frame and seen from the model's
  view: d = P + w (d_t - P), with w = 0.5 everywhere, and w from the confidence map
  (w = clip(2 - sigma / median(sigma), 0, 1), the median over the canonical map: the whole residual
  where sigma is below its median, none where it is twice that).

Regions come from the target's landmarks (the canonical mesh's triangles rasterised in the photo,
each triangle labelled by where its centroid lies on MediaPipe's canonical face): forehead, eyes,
nose, cheeks, mouth, jaw; ``outside`` is face in the ground truth that the landmark mesh does not
cover (the prior's extension).  Per region: the mean normal angle error (MAD, degrees) and the RMS of
the log-depth error after the whole face's scale alignment (SIDE's residual, x1e-2).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from lap_model import metrics
from lap_model.compare import MediaPipeRow, PriorRow, Target, target_face_depth, targets_from_evalset
from lap_model.face_mesh import load_canonical_mesh
from lap_model.metrics import network_input as _to_tensor
from lap_model.prior import inputs_for, mesh_triangles
from lap_model.raster import rasterize
from lap_model.renderer import warp_canonical

REGIONS = ("forehead", "eyes", "nose", "cheeks", "mouth", "jaw", "outside")
ROWS = ("MediaPipe face mesh", "landmark prior alone", "LAP d_t", "P + 0.5 (d_t - P)", "P + w_conf (d_t - P)")


def triangle_regions() -> np.ndarray:
    """(898,) index into REGIONS of each canonical-mesh triangle, by its centroid (template cm)."""
    v = load_canonical_mesh()["vertices"].astype(np.float64)
    c = v[mesh_triangles()].mean(axis=1)
    eye_y = v[[33, 133, 263, 362]][:, 1].mean()
    mouth_y = v[[13, 14]][:, 1].mean()
    x, y = np.abs(c[:, 0]), c[:, 1]
    eye_centres = v[[33, 133]].mean(0), v[[263, 362]].mean(0)
    near_eye = np.minimum(*(np.linalg.norm(c[:, :2] - e[:2], axis=1) for e in eye_centres)) < 1.6
    out = np.full(len(c), REGIONS.index("cheeks"))
    out[y < mouth_y - 1.3] = REGIONS.index("jaw")
    out[(x > 4.5) & (y < mouth_y)] = REGIONS.index("jaw")
    out[(x < 2.6) & (np.abs(y - mouth_y) <= 1.3)] = REGIONS.index("mouth")
    out[(x < 1.8) & (y > mouth_y + 1.3) & (y < eye_y + 0.3)] = REGIONS.index("nose")
    out[near_eye] = REGIONS.index("eyes")
    out[y > eye_y + 1.8] = REGIONS.index("forehead")
    return out


def region_map(target: Target, tri_region: np.ndarray) -> np.ndarray:
    """(S, S) region index of each pixel (-1 off the face), from the target's landmarks."""
    size = target.gt_depth.shape[0]
    points = target.landmarks[0][:468]
    frags = rasterize(points[:, :2], 1.0 + points[:, 2] / 1e4, mesh_triangles(), size, cull=0)
    out = np.where(frags.covered, tri_region[np.maximum(frags.triangle, 0)], REGIONS.index("outside"))
    return np.where(np.isfinite(target.gt_depth), out, -1)


@torch.no_grad()
def model_rows(model, target: Target):
    """(d_t, the two blends) as (depth, cover) pairs in the target view, and residual sizes (mm)."""
    cfg = model.cfg
    photos = torch.stack([_to_tensor(target.images[0])])[None]
    prior = inputs_for(target.landmarks[:1], target.images[0].shape[0], cfg.renderer)
    out = model(photos, target_index=0, resolution=64, personalize=True, render_set=False, prior=prior)
    d_t, cover = target_face_depth(out, cfg, target.gt_depth.shape[0])
    p, dt = prior.depth, out.target_depth
    sigma = out.target_conf[:, 0]
    w_conf = (2 - sigma / sigma.median()).clamp(0, 1)
    rows = [(d_t, cover)]
    for w in (0.5, w_conf):
        blend = p + w * (dt - p)
        ones = torch.ones_like(blend)[:, None]
        _, _, view_depth = warp_canonical(ones, blend, out.target_view, cfg.renderer)
        rows.append((view_depth[0].numpy(), cover))
    canon = torch.from_numpy(_canonical_face(p.shape[-1]))
    sizes = {
        "canonical residual |d_c - P| mm": float((out.canon_depth - p)[0][canon].abs().mean() * 1000),
        "personalisation |d_t - d_c| mm": float((dt - out.canon_depth)[0][canon].abs().mean() * 1000),
        "prior relief (P max - min) mm": float((p[0][canon].max() - p[0][canon].min()) * 1000),
    }
    return rows, sizes


def _canonical_face(size: int) -> np.ndarray:
    from lap_model.inference.face_region import canonical_face_mask

    return canonical_face_mask(size)


def per_pixel_errors(depth, gt, common, fov):
    """(log-depth error after the common-mask alignment, normal angle) maps (S, S)."""
    d = torch.from_numpy(np.nan_to_num(depth, nan=1.0).astype(np.float32))[None]
    g = torch.from_numpy(gt.astype(np.float32))[None]
    diff = torch.log(d) - torch.log(g.nan_to_num(1.0))
    diff = diff - diff[common].mean()
    angle = metrics.angle_map_deg(metrics.normals_from_depth(d, fov), metrics.normals_from_depth(g, fov))
    return diff[0].numpy(), angle[0].numpy()


def analyse(dataset, model, tri_region) -> dict:
    targets = targets_from_evalset(dataset, 1)
    peers = [MediaPipeRow(), PriorRow(1)]
    sq = np.zeros((len(ROWS), len(REGIONS)))
    ang = np.zeros((len(ROWS), len(REGIONS)))
    count = np.zeros(len(REGIONS))
    sizes, scored = [], 0
    for target in targets:
        preds = [r.predict(target) for r in peers]
        if any(p is None for p in preds):
            continue
        mine, size_row = model_rows(model, target)
        preds += mine
        gt = torch.from_numpy(target.gt_depth.astype(np.float32))[None]
        # Beyond the landmark mesh MediaPipe has no depth: there the common pixels are the other rows'.
        beyond = metrics.evaluation_mask(gt)
        for _, cover in preds[1:]:
            beyond &= metrics.erode_mask(torch.from_numpy(cover)[None], 1)
        common = beyond & metrics.erode_mask(torch.from_numpy(preds[0][1])[None], 1)
        if not bool(common.any()):
            continue
        scored += 1
        sizes.append(size_row)
        regions = region_map(target, tri_region)
        c, b = common[0].numpy(), beyond[0].numpy()
        for i, (depth, _) in enumerate(preds):
            diff, angle = per_pixel_errors(depth, target.gt_depth, beyond if i else common, 10.0)
            for k in range(len(REGIONS)):
                sel = (b if k == len(REGIONS) - 1 else c) & (regions == k)
                sq[i, k] += float((diff[sel] ** 2).sum())
                ang[i, k] += float(angle[sel].sum())
                if i == 1:
                    count[k] += sel.sum()
    sq[0, -1] = ang[0, -1] = np.nan  # MediaPipe's mesh does not reach outside itself
    safe = np.maximum(count, 1)
    return {
        "targets": scored,
        "pixels": dict(zip(REGIONS, count.astype(int).tolist(), strict=True)),
        "mad_deg": {row: dict(zip(REGIONS, (ang[i] / safe).round(2).tolist(), strict=True))
                    for i, row in enumerate(ROWS)},  # fmt: skip
        "log_depth_rms_x1e2": {
            row: dict(zip(REGIONS, (100 * np.sqrt(sq[i] / safe)).round(3).tolist(), strict=True))
            for i, row in enumerate(ROWS)
        },
        "residual_mm": {k: round(float(np.mean([s[k] for s in sizes])), 3) for k in sizes[0]},
    }


def table(result: dict, key: str) -> str:
    lines = ["| row | " + " | ".join(REGIONS) + " |", "|---|" + "---|" * len(REGIONS)]
    for row, values in result[key].items():
        lines.append(f"| {row} | " + " | ".join("-" if values[r] != values[r] else f"{values[r]:.2f}"
                                                for r in REGIONS) + " |")  # fmt: skip
    return "\n".join(lines)


def main(argv=None) -> int:
    from lap_model.compare import load_row_model
    from lap_model.evaluate import _row_model

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dataset", nargs="+")
    p.add_argument("--model", action="append", default=[], help="registered id, checkpoint or weights")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    tri_region = triangle_regions()
    results = {}
    for name in args.model or ["lap-default"]:
        model = load_row_model() if name == "lap-default" else _row_model(name)
        for dataset in args.dataset:
            r = analyse(dataset, model.eval(), tri_region)
            results[f"{name} on {dataset}"] = r
            print(f"## {name} on {dataset} ({r['targets']} targets)\n\nMAD (deg) per region\n\n"
                  f"{table(r, 'mad_deg')}\n\nlog-depth RMS (x1e-2)\n\n{table(r, 'log_depth_rms_x1e2')}\n\n"
                  f"pixels {r['pixels']}\nresidual sizes (mm) {r['residual_mm']}\n", flush=True)  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

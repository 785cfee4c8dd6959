"""Does the full head follow LAP?  The head's face against the face relief on held-out synthetic faces,
and the head's skull against the range of ICT-FaceKit's identities.

    python scripts/make_testset.py runs/testset
    python scripts/measure_head_geometry.py runs/testset/synthetic_heldout [--identities 30] [--json OUT]

Each photo of the set is reconstructed on its own (one photo, 64 px, the shipped model, the photo
already a crop) and its head built.  Both assets are depth maps in the photo's own camera: the
relief's is the reconstruction's ``depth_view``; the head (the neutral head plus its shape keys at
the photo's weights) is moved by the predicted view and z-buffered.  Both are scored against the
true depth (SIDE x1e-2, MAD deg; :mod:`lap_model.metrics`) on the same pixels: where the truth, the
relief and the head's face all are.

The skull: the fitted identity's head in the template frame (centimetres, before the fit's scale)
has a width (ear to ear), a length (brow to the back of the head) and a height (chin to crown);
their ratios are compared with those of 500 ICT identities drawn as the second generator draws them
(standard normal coefficients clipped at 2.5).
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np
import torch

from lap_model import camera, metrics
from lap_model.config import ReconstructOptions
from lap_model.data.evalset import group_by_identity, read_evalset
from lap_model.errors import LapError
from lap_model.head.build import build_head
from lap_model.head.fit import vertices
from lap_model.head.template import SKIN_PARTS, load_template
from lap_model.inference.loading import load_model
from lap_model.raster import rasterize
from lap_model.reconstruct import reconstruct

OPTIONS = ReconstructOptions(resolution=64, detect=False)


def head_view_depth(head, rec, size: int) -> np.ndarray:
    """(size, size) the head's depth in the photo's camera (NaN where it is not), its face part only."""
    posed = head.vertices + np.tensordot(head.expression_weights, head.shape_key_deltas, 1)
    points = camera.view_transform(posed / head.scale, rec.view.rotation_deg, rec.view.translation,
                                   rec.rot_center_depth)  # fmt: skip
    pixels = camera.project(points, size, rec.fov_deg)
    frags = rasterize(pixels, points[:, 2], load_template().triangles(SKIN_PARTS), size, cull=0)
    face = rasterize(pixels, points[:, 2], load_template().triangles(("face",)), size, cull=0)
    both = face.covered & frags.covered
    with np.errstate(invalid="ignore"):  # depths are inf where nothing is drawn
        seen_face = both & (np.abs(np.where(both, face.depth - frags.depth, 1.0)) < 1e-6)  # in front
    return np.where(seen_face, frags.depth, np.nan)


def scores(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray, fov: float) -> tuple[float, float]:
    p, g, m = (torch.from_numpy(np.asarray(a))[None] for a in (np.nan_to_num(pred, nan=1.0), gt, mask))
    side = float(metrics.side(p.float(), g.float(), m)[0]) / metrics.SIDE_TABLE_UNIT
    return side, float(metrics.mad(p.float(), g.float(), m, fov)[0])


def resized(depth: np.ndarray, size: int) -> np.ndarray:
    if depth.shape[0] == size:
        return depth
    import cv2

    return cv2.resize(depth, (size, size), interpolation=cv2.INTER_NEAREST)


def face_rows(root: str, identities: int) -> dict:
    model = load_model()
    groups = group_by_identity(read_evalset(root))
    rows = {"relief": [], "head": []}
    skulls, skipped = [], 0
    for name in sorted(groups)[:identities]:
        for sample in groups[name]:
            rec = reconstruct([sample.image], options=OPTIONS, model=model)
            try:
                head = build_head(rec, 1.0, texture_size=None)
            except LapError as error:  # a photo where MediaPipe finds no landmarks has no head: counted
                print(f"{name}/{sample.name}: no head ({error})")
                skipped += 1
                continue
            size = sample.depth.shape[0]
            relief = resized(rec.depth_view, size)
            ours = head_view_depth(head, rec, size)
            truth = torch.from_numpy(sample.depth.astype(np.float32))[None]
            both = torch.from_numpy(np.isfinite(relief) & np.isfinite(ours))[None]
            mask = metrics.evaluation_mask(truth, both)[0].numpy()
            if mask.sum() < 16:
                skipped += 1
                continue
            for key, pred in (("relief", relief), ("head", ours)):
                rows[key].append(scores(pred, sample.depth, mask, rec.fov_deg))
            skulls.append(head.identity)
    return {"rows": rows, "identities": skulls, "skipped": skipped}


def skull_ratios(identity: np.ndarray) -> tuple[float, float]:
    """(width / length, height / length) of the template-frame head of identity coefficients (100,)."""
    template = load_template()
    head = vertices(template, np.asarray(identity, np.float64), None)[template.skin]
    width, height, length = np.ptp(head, axis=0)
    return float(width / length), float(height / length)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root")
    parser.add_argument("--identities", type=int, default=30)
    parser.add_argument("--json")
    args = parser.parse_args()
    found = face_rows(args.root, args.identities)
    result = {}
    for key, values in found["rows"].items():
        side, mad = (statistics.mean(v[k] for v in values) for k in (0, 1))
        result[key] = {"side": side, "mad": mad, "photos": len(values)}
        print(f"{key:7s} SIDE {side:.3f}  MAD {mad:.2f}  ({len(values)} photos, same pixels)")
    rel = {k: result["head"][k] / result["relief"][k] - 1 for k in ("side", "mad")}
    print(f"head against relief: SIDE {rel['side']:+.1%}, MAD {rel['mad']:+.1%}; skipped {found['skipped']}")
    rng = np.random.default_rng(0)
    drawn = np.array([skull_ratios(np.clip(rng.standard_normal(100), -2.5, 2.5)) for _ in range(500)])
    fitted = np.array([skull_ratios(i) for i in found["identities"]])
    lo, hi = drawn.min(0), drawn.max(0)
    inside = ((fitted >= lo) & (fitted <= hi)).all(1)
    print(f"skull width/length, height/length: ICT range {lo.round(3)}-{hi.round(3)}; fitted "
          f"{fitted.min(0).round(3)}-{fitted.max(0).round(3)}; inside {inside.sum()}/{len(inside)}")
    result.update(relative=rel, skipped=found["skipped"], skull={
        "ict_range": [lo.tolist(), hi.tolist()],
        "fitted_range": [fitted.min(0).tolist(), fitted.max(0).tolist()],
        "inside": int(inside.sum()), "heads": len(inside)})  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()

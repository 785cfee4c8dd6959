"""The full head's face against the face relief under other deformation settings, and where the head's
extra depth error lies (research/README.md, "Where the head leaves the relief").

    python scripts/make_testset.py runs/testset
    OMP_NUM_THREADS=2 python research/head_deform_options.py '[{}, {"depth_weight": 10.0}]' \
        --identities 30 [--error-map out.png]

Each row is ``lap_model.head.deform.DeformOptions`` overrides (``smooth``, ``anchor``,
``landmark_weight``, ``depth_weight``) plus optionally ``max_offset_cm`` (the depth rows' offset cap),
scored as ``scripts/measure_head_geometry.py`` scores the shipped settings: SIDE / MAD of the relief
and of the head on the pixels both cover, and the head's excess.  ``--error-map`` writes, for the
first row, the squared scale-free log-depth error per pixel accumulated over every photo: the relief,
the head, and the head's excess, side by side.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def _geometry_script():
    spec = importlib.util.spec_from_file_location("measure_head_geometry",
                                                  ROOT / "scripts" / "measure_head_geometry.py")  # fmt: skip
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _scale_free_error(pred, truth, mask):
    d = np.log(np.where(mask, pred, 1.0)) - np.log(np.where(mask, truth, 1.0))
    return np.where(mask, d - d[mask].mean(), 0.0) ** 2


def run_row(mhg, overrides: dict, root: str, identities: int, error_map: bool):
    """(relief SIDE / MAD, head SIDE / MAD, accumulated error maps or None) under ``overrides``."""
    from lap_model import metrics
    from lap_model.head import build, deform
    from lap_model.reconstruct import load_model

    overrides = dict(overrides)
    cap = overrides.pop("max_offset_cm", 1.5)
    opts = dataclasses.replace(deform.DeformOptions(), **overrides)
    plain_field, plain_targets = deform.residual_field, deform.depth_targets
    build.deform.residual_field = lambda *a, **k: plain_field(*a[:4], opts)
    build.deform.depth_targets = lambda *a, **k: plain_targets(*a[:5], max_offset_cm=cap)
    try:
        model, rows, acc = load_model(), {"relief": [], "head": []}, None
        groups = mhg.group_by_identity(mhg.read_evalset(root))
        for name in sorted(groups)[:identities]:
            for sample in groups[name]:
                rec = mhg.reconstruct([sample.image], options=mhg.OPTIONS, model=model)
                head = mhg.build_head(rec, 1.0, texture_size=None)
                size = sample.depth.shape[0]
                relief, ours = mhg.resized(rec.depth_view, size), mhg.head_view_depth(head, rec, size)
                truth = torch.from_numpy(sample.depth.astype(np.float32))[None]
                both = torch.from_numpy(np.isfinite(relief) & np.isfinite(ours))[None]
                mask = metrics.evaluation_mask(truth, both)[0].numpy()
                if mask.sum() < 16:
                    continue
                for key, pred in (("relief", relief), ("head", ours)):
                    rows[key].append(mhg.scores(pred, sample.depth, mask, rec.fov_deg))
                if error_map:
                    acc = np.zeros((size, size, 3)) if acc is None else acc
                    acc[..., 0] += _scale_free_error(relief, sample.depth, mask)
                    acc[..., 1] += _scale_free_error(ours, sample.depth, mask)
                    acc[..., 2] += mask
    finally:
        build.deform.residual_field, build.deform.depth_targets = plain_field, plain_targets
    return np.mean(rows["relief"], 0), np.mean(rows["head"], 0), acc


def write_error_map(acc: np.ndarray, path: str) -> None:
    import cv2

    count = np.maximum(acc[..., 2], 1)
    relief, head = acc[..., 0] / count, acc[..., 1] / count
    panels = np.concatenate([relief, head, head - relief], 1)
    scaled = np.clip(128 + panels / np.percentile(np.abs(panels), 99) * 127, 0, 255).astype(np.uint8)
    image = cv2.applyColorMap(scaled, cv2.COLORMAP_JET)
    cv2.imwrite(path, cv2.resize(image, None, fx=4, fy=4, interpolation=cv2.INTER_NEAREST))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rows", help="a JSON list of overrides, one row each")
    parser.add_argument("--root", default="runs/testset/synthetic_heldout")
    parser.add_argument("--identities", type=int, default=30)
    parser.add_argument("--error-map", help="write the first row's accumulated error maps here (PNG)")
    args = parser.parse_args()
    mhg = _geometry_script()
    for i, overrides in enumerate(json.loads(args.rows)):
        mapped = bool(args.error_map) and i == 0
        relief, head, acc = run_row(mhg, overrides, args.root, args.identities, mapped)
        excess = 100 * (head / relief - 1)
        print(f"{json.dumps(overrides):48s} relief {relief[0]:.4f} / {relief[1]:.3f}  head {head[0]:.4f} / "
              f"{head[1]:.3f}  (+{excess[0]:.1f} % / +{excess[1]:.1f} %)", flush=True)
        if acc is not None:
            write_error_map(acc, args.error_map)


if __name__ == "__main__":
    main()

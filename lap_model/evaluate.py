"""``lap-eval``: SIDE, MAD and SSIM on a dataset in the evaluation format (docs/data.md).

Protocol (Unsup3D's): the predicted depth is the target's depth in its own view (the renderer's
z-buffer of d_t seen from the predicted viewpoint) at the photo's size; the ground truth is the
photo's depth along the camera axis (NaN outside the face); both masks are eroded by one pixel;
normals for MAD come from each depth with the same camera.  SSIM compares the model's
re-rendering with the photo in the face region.  Each photo of an identity is the target once; with
``n_photos = k`` its set is the target and the next k - 1 photos of the identity (cyclically).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from . import metrics
from .data.evalset import group_by_identity as _group_by_identity
from .metrics import network_input as _to_tensor
from .model import LAPModel
from .prior import inputs_for


@dataclass
class EvalResult:
    count: int
    side: tuple[float, float]  # mean, std (x1e-2)
    mad: tuple[float, float]  # degrees
    ssim: tuple[float, float]

    def as_dict(self) -> dict:
        return {"count": self.count, "side_x1e2": self.side, "mad_deg": self.mad, "ssim": self.ssim}


def _landmarks(samples) -> list:
    """Each sample photo's MediaPipe landmarks (None where none are found: the mean face stands in)."""
    from .landmarker import find_landmarks

    found = [find_landmarks(s.image) for s in samples]
    return [f[0] if f else None for f in found]


def _scores(out, sample, fov: float) -> tuple[float, float, float] | None:
    """(SIDE x1e-2, MAD deg, SSIM) of one forward pass's target against ``sample``'s ground truth, or
    None when no pixel is usable."""
    gt = torch.from_numpy(sample.depth.astype(np.float32))[None]
    size = gt.shape[-1]
    pred, pred_mask = out.target_view_depth, out.target_mask
    if pred.shape[-1] != size:
        pred = F.interpolate(pred[:, None], size=(size, size), mode="bilinear", align_corners=True)[:, 0]
        pred_mask = F.interpolate(pred_mask[:, None].float(), size=(size, size), mode="nearest")[:, 0] > 0.5
    mask = metrics.evaluation_mask(gt, pred_mask.cpu())
    if not bool(mask.any()):
        return None
    side = float(metrics.side(pred.cpu(), gt, mask)[0]) / metrics.SIDE_TABLE_UNIT
    mad = float(metrics.mad(pred.cpu(), gt, mask, fov)[0])
    recon = F.interpolate(out.target_recon, size=(size, size), mode="bilinear", align_corners=False)
    photo = torch.from_numpy(sample.image.astype(np.float32)).permute(2, 0, 1)[None]
    face = torch.isfinite(gt) & pred_mask.cpu()
    return side, mad, float(metrics.ssim((recon.cpu() / 2 + 0.5).clamp(0, 1), photo, face)[0])


@torch.no_grad()
def evaluate(
    model: LAPModel,
    root: str | Path,
    n_photos: int = 1,
    resolution: int = 64,
    device: str = "cpu",
    max_identities: int | None = None,
    personalize: bool = True,
    collection_fit=None,
) -> EvalResult:
    """``collection_fit``: a CollectionFitConfig to run the product's collection fit after each forward
    pass (from its ``min_photos`` on; None: the networks alone)."""
    from .data.evalset import read_evalset
    from .inference.collection_fit import fitted_output

    model = model.to(device).eval()
    groups = _group_by_identity(read_evalset(root))
    if not groups:
        raise ValueError(f"{root}: no evaluation samples found (see docs/data.md for the format)")
    names = sorted(groups)[:max_identities]
    sides, mads, ssims = [], [], []
    fov = model.cfg.renderer.fov_deg
    for ident in names:
        samples = groups[ident]
        photos = torch.stack([_to_tensor(s.image) for s in samples]).to(device)
        marks = _landmarks(samples) if model.cfg.prior == "landmarks" else None
        for t in range(len(samples)):
            idx = [(t + k) % len(samples) for k in range(min(n_photos, len(samples)))]
            prior = None
            if marks is not None:  # the model stands on the photos' landmark prior, as in inference
                side = samples[0].image.shape[0]
                prior = inputs_for([marks[i] for i in idx], side, model.cfg.renderer, device)
            out = model(
                photos[idx][None],
                target_index=0,
                resolution=resolution,
                personalize=personalize,
                render_set=False,
                prior=prior,
            )
            out, _ = fitted_output(model, out, photos[idx][None], collection_fit)
            scores = _scores(out, samples[t], fov)
            if scores is not None:
                for values, score in zip((sides, mads, ssims), scores, strict=True):
                    values.append(score)
    if not sides:
        raise ValueError(f"{root}: no photo had a usable evaluation mask")
    return EvalResult(len(sides), metrics.summarize(sides), metrics.summarize(mads), metrics.summarize(ssims))


def _parser():
    import argparse

    p = argparse.ArgumentParser(prog="lap-eval", description=main.__doc__)
    p.add_argument(
        "dataset", nargs="+",
        help="a folder in the evaluation format: <set>/<identity>/<name>.png + .depth.npy; with --compare "
        "several (one table each, e.g. the canonical-mesh and the ICT held-out sets)",
    )  # fmt: skip
    p.add_argument("--weights", default=None, help="a weights file (default: the shipped model)")
    p.add_argument("--photos", type=int, default=1, help="photos aggregated per target (1 = single image)")
    p.add_argument("--resolution", type=int, default=64)
    p.add_argument("--no-personalize", action="store_true", help="use d_c instead of the refined d_t")
    p.add_argument("--collection-fit", action="store_true",
                   help="run the product's collection fit after the networks (from 3 photos on); "
                   "--compare has rows with and without it")  # fmt: skip
    p.add_argument("--max-identities", type=int, default=None)
    p.add_argument("--device", default="cpu")
    p.add_argument("--json", default=None, help="also write the numbers to this JSON file")
    p.add_argument(
        "--compare",
        action="store_true",
        help="the side-by-side table on the same pixels: MediaPipe alone, the landmark prior, this model "
        "at 1, 2, 4 and 6 photos and LAP without the prior (lap_model/compare.py)",
    )
    p.add_argument("--checkpoint", default=None, help="score a training checkpoint instead of --weights")
    p.add_argument("--extra", action="append", default=[], metavar="MODEL",
                   help="with --compare: one more row at one photo, a registered model id, a training "
                   "checkpoint or a weights file (repeatable)")  # fmt: skip
    p.add_argument("--full-extra", action="append", default=[], metavar="MODEL",
                   help="with --compare: another model at every --counts count as the product runs it "
                   "(a before/after beside this model; repeatable)")  # fmt: skip
    p.add_argument("--counts", type=int, nargs="+", default=[1, 2, 4, 6],
                   help="with --compare: the photo counts of this model's rows")  # fmt: skip
    p.add_argument("--jobs", type=int, default=1, help="with --compare: worker processes (one thread each)")
    return p


def main(argv=None) -> int:
    """``lap-eval DATASET [--weights FILE] [--photos K]``: SIDE (x1e-2), MAD (deg) and SSIM, mean and std."""
    from .errors import LapError

    args = _parser().parse_args(argv)
    if args.compare:
        return _compare_main(args)
    if len(args.dataset) > 1:
        print("lap-eval: several datasets need --compare", file=sys.stderr)
        return 2
    args.dataset = args.dataset[0]
    try:
        from .compare import load_row_model
        from .config import CollectionFitConfig

        model = load_row_model(args.weights, args.checkpoint)
        res = evaluate(
            model,
            args.dataset,
            n_photos=args.photos,
            resolution=args.resolution,
            device=args.device,
            max_identities=args.max_identities,
            personalize=not args.no_personalize,
            collection_fit=CollectionFitConfig() if args.collection_fit else None,
        )
    except (LapError, ValueError) as exc:
        print(f"lap-eval: {exc}", file=sys.stderr)
        return 2
    print(
        f"photos={args.photos} n={res.count}  SIDE(x1e-2) {res.side[0]:.3f} ± {res.side[1]:.3f}  "
        f"MAD(deg) {res.mad[0]:.2f} ± {res.mad[1]:.2f}  SSIM {res.ssim[0]:.3f} ± {res.ssim[1]:.3f}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(res.as_dict(), indent=2))
    return 0


def _row_model(name: str):
    """A registered model id, a training checkpoint (``.../checkpoint.safetensors``, as lap-train
    writes it), else a weights file."""
    from .compare import load_row_model
    from .train import CHECKPOINT_NAME
    from .weights import registered_ids

    if name in registered_ids():
        return load_row_model(registered=name)
    if Path(name).name == CHECKPOINT_NAME:
        return load_row_model(checkpoint=name)
    return load_row_model(weights=name)


def _compare_main(args) -> int:
    from .compare import format_table, load_row_model, run_comparison
    from .errors import LapError

    tables = {}
    try:
        ours = load_row_model(args.weights, args.checkpoint)
        baseline = load_row_model(registered="lap-noprior")
        extra = [(f"{name}, 1 photo", _row_model(name)) for name in args.extra]
        full = [(name, _row_model(name)) for name in args.full_extra]
        for dataset in args.dataset:
            table, count = run_comparison(dataset, ours, baseline, counts=tuple(args.counts), extra=extra,
                                          max_identities=args.max_identities, full_extra=full,
                                          jobs=args.jobs)  # fmt: skip
            print(f"## {dataset}\n\n{format_table(table, count)}\n", flush=True)
            tables[str(dataset)] = {"targets": count, "rows": table}
    except (LapError, ValueError) as exc:
        print(f"lap-eval: {exc}", file=sys.stderr)
        return 2
    if args.json:
        only = next(iter(tables.values()))["rows"] if len(tables) == 1 else tables
        Path(args.json).write_text(json.dumps(only, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())

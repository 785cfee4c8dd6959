"""Side-by-side depth scores on the same pixels: LAP (with and without its prior) against MediaPipe.

Every row of a comparison is scored on the *same* pixels of every target photo: the intersection of
the ground truth's face (eroded by one pixel, Unsup3D's protocol) with what every row covers (each
eroded by one pixel too).  Beside its scores, each row reports its own coverage: the share of the
ground-truth face it covers.

Rows (``Method``): a LAP model at k photos (:class:`ModelRow`); MediaPipe's face mesh alone
(:class:`MediaPipeRow`: the 468 landmarks triangulated with the canonical mesh and z-buffered in the
photo's camera, vertex (u, v) at depth 1 + w / f); the landmark prior alone (:class:`PriorRow`: the
aggregated canonical prior rendered from the landmark pose, no network).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from . import camera, metrics
from .config import RendererConfig
from .landmarker import find_landmarks
from .prior import inputs_for, mesh_triangles, photo_prior, set_prior


@dataclass
class Target:
    """One scored photo and the set it is reconstructed from (the target first)."""

    images: list[np.ndarray]  # (S, S, 3) float [0, 1], the set
    landmarks: list[np.ndarray | None]  # per photo of the set, in its pixels
    gt_depth: np.ndarray  # (S, S), NaN off the face


@dataclass
class RowScores:
    name: str
    side: list[float] = field(default_factory=list)
    mad: list[float] = field(default_factory=list)
    coverage: list[float] = field(default_factory=list)

    def summary(self) -> dict:
        return {
            "name": self.name,
            "count": len(self.side),
            "side_x1e2": metrics.summarize(self.side) if self.side else (float("nan"),) * 2,
            "mad_deg": metrics.summarize(self.mad) if self.mad else (float("nan"),) * 2,
            "coverage": float(np.mean(self.coverage)) if self.coverage else float("nan"),
        }


class MediaPipeRow:
    """MediaPipe's face mesh alone, rasterised in the photo's own camera (the peer of issue 9)."""

    def __init__(self, cfg: RendererConfig | None = None, name: str = "MediaPipe face mesh alone"):
        self.cfg, self.name = cfg or RendererConfig(), name

    def predict(self, target: Target) -> tuple[np.ndarray, np.ndarray] | None:
        from .raster import rasterize

        points = target.landmarks[0]
        if points is None:
            return None
        size = target.gt_depth.shape[0]
        depth = 1.0 + points[:468, 2] / camera.focal_length(size, self.cfg.fov_deg)
        frags = rasterize(points[:468, :2], depth, mesh_triangles(), size, cull=0)
        return np.where(frags.covered, frags.depth, np.nan), frags.covered


class PriorRow:
    """The aggregated landmark prior rendered from the target's landmark pose (no network)."""

    def __init__(self, photos: int, cfg: RendererConfig | None = None):
        self.cfg, self.photos = cfg or RendererConfig(), photos
        self.name = f"landmark prior alone, {photos} photo(s)"

    def predict(self, target: Target) -> tuple[np.ndarray, np.ndarray] | None:
        from .renderer import warp_canonical

        size = target.gt_depth.shape[0]
        priors = [photo_prior(p, size, self.cfg) for p in target.landmarks[: self.photos]]
        sp = set_prior(priors, self.cfg)
        depth, view = torch.from_numpy(sp.depth)[None], torch.from_numpy(sp.view[:1])
        mask = torch.from_numpy(sp.mask.astype(np.float32))[None, None]
        seen, cover, view_depth = warp_canonical(mask, depth, view, self.cfg, size)
        return view_depth[0].numpy(), (cover[0] & (seen[0, 0] > 0.5)).numpy()


class ModelRow:
    """A LAP model reconstructing the target from ``photos`` photos (itself first)."""

    def __init__(self, model, name: str, photos: int = 1, personalize: bool = True, fit=None):
        self.model, self.name, self.photos, self.personalize = model.eval(), name, photos, personalize
        self.fit = fit  # a CollectionFitConfig: the product's collection fit after the forward pass

    @torch.no_grad()
    def predict(self, target: Target) -> tuple[np.ndarray, np.ndarray] | None:
        from .metrics import network_input as _to_tensor

        images = target.images[: self.photos]
        photos = torch.stack([_to_tensor(im) for im in images])[None]
        cfg = self.model.cfg
        prior = None
        if cfg.prior == "landmarks":
            prior = inputs_for(target.landmarks[: self.photos], images[0].shape[0], cfg.renderer)
        out = self.model(photos, target_index=0, resolution=64, personalize=self.personalize,
                         render_set=False, prior=prior)  # fmt: skip
        if self.fit is not None:
            from .inference.collection_fit import fitted_output

            out, _ = fitted_output(self.model, out, photos, self.fit)
        return target_face_depth(out, cfg, target.gt_depth.shape[0])


def target_face_depth(out, cfg, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(depth, cover) (size, size) of a forward pass's target (batch item 0) in its own view, covered
    where the mesh is and the face region lies (as reconstructions cut it); ``cfg`` the ModelConfig."""
    from .inference.conversion import face_masks as _face_masks

    _, seen = _face_masks(out, 64, cfg)
    return _at_size(out.target_view_depth[0], out.target_mask[0] & torch.from_numpy(seen), size)


def _at_size(depth: torch.Tensor, cover: torch.Tensor, size: int) -> tuple[np.ndarray, np.ndarray]:
    if depth.shape[-1] != size:
        depth = torch.nn.functional.interpolate(depth[None, None], size=(size, size), mode="bilinear")[0, 0]
        cover = torch.nn.functional.interpolate(cover[None, None].float(), size=(size, size))[0, 0] > 0.5
    return depth.numpy(), cover.numpy()


def targets_from_evalset(root, n_photos: int, max_identities: int | None = None) -> list[Target]:
    """Every photo of every identity as a target, its set the next ``n_photos - 1`` photos (cyclic);
    MediaPipe runs once per photo."""
    from .data.evalset import group_by_identity as _group_by_identity
    from .data.evalset import read_evalset

    groups = _group_by_identity(read_evalset(root))
    out = []
    for ident in sorted(groups)[:max_identities]:
        samples = groups[ident]
        marks = []
        for s in samples:
            found = find_landmarks(s.image)
            marks.append(found[0] if found else None)
        for t in range(len(samples)):
            idx = [(t + k) % len(samples) for k in range(min(n_photos, len(samples)))]
            out.append(Target([samples[i].image for i in idx], [marks[i] for i in idx], samples[t].depth))
    return out


def compare(targets: list[Target], rows: list, fov_deg: float = camera.FOV_DEG, jobs: int = 1) -> list[dict]:
    """Score every row on the pixels all rows cover (module docstring).  Returns one summary per row.

    ``jobs`` > 1 scores slices of the targets in that many forked processes (one thread each; the
    collection fit is small enough that two processes on two cores are twice as fast as two threads)."""
    scores = [RowScores(r.name) for r in rows]
    for per_row in _scored(targets, rows, fov_deg, jobs):
        if per_row is None:
            continue
        for row, (side, mad, coverage) in zip(scores, per_row, strict=True):
            row.side.append(side)
            row.mad.append(mad)
            row.coverage.append(coverage)
    return [s.summary() for s in scores]


_JOB: tuple = ()  # (targets, rows, fov) for forked workers: inherited, never pickled


def _scored(targets, rows, fov_deg, jobs):
    if jobs <= 1 or len(targets) < 2 * jobs:
        return [score_target(t, rows, fov_deg) for t in targets]
    import multiprocessing

    global _JOB
    _JOB = (targets, rows, fov_deg)
    bounds = np.linspace(0, len(targets), jobs + 1).astype(int)
    with multiprocessing.get_context("fork").Pool(jobs) as pool:
        parts = pool.map(_score_slice, list(zip(bounds[:-1], bounds[1:], strict=True)))
    _JOB = ()
    return [r for part in parts for r in part]


def _score_slice(bounds):
    torch.set_num_threads(1)
    targets, rows, fov_deg = _JOB
    return [score_target(t, rows, fov_deg) for t in targets[bounds[0] : bounds[1]]]


def score_target(target: Target, rows: list, fov_deg: float) -> list[tuple[float, float, float]] | None:
    """(SIDE x1e2, MAD deg, coverage) of each row on one target's common pixels, or None where a row
    cannot score it (no landmarks: it then drops for every row) or no pixel is common."""
    gt = torch.from_numpy(target.gt_depth.astype(np.float32))[None]
    face = metrics.evaluation_mask(gt)
    preds = [r.predict(target) for r in rows]
    if any(p is None for p in preds):
        return None
    common = face.clone()
    for _, cover in preds:
        common &= metrics.erode_mask(torch.from_numpy(cover)[None], 1)
    if not bool(common.any()):
        return None
    out = []
    for depth, cover in preds:
        d = torch.from_numpy(np.nan_to_num(depth, nan=1.0).astype(np.float32))[None]
        out.append((
            float(metrics.side(d, gt, common)[0]) / metrics.SIDE_TABLE_UNIT,
            float(metrics.mad(d, gt, common, fov_deg)[0]),
            float((torch.from_numpy(cover)[None] & face).sum() / face.sum()),
        ))  # fmt: skip
    return out


def format_table(summaries: list[dict], n_targets: int) -> str:
    lines = [
        f"{n_targets} targets; every row scored on the same pixels (see lap_model/compare.py)",
        "| method | SIDE (x1e-2) | MAD (deg) | coverage | scored |",
        "|---|---|---|---|---|",
    ]
    for s in summaries:
        lines.append(
            f"| {s['name']} | {s['side_x1e2'][0]:.3f} ± {s['side_x1e2'][1]:.3f} | "
            f"{s['mad_deg'][0]:.2f} ± {s['mad_deg'][1]:.2f} | {s['coverage']:.1%} | {s['count']} |"
        )
    return "\n".join(lines)


def standard_rows(ours, baseline=None, counts=(1, 2, 4, 6), extra=(), full_extra=()) -> list:
    """Issue 9's rows: MediaPipe alone, the prior alone (1 and max photos), LAP with the prior at each
    count as the product runs it (the collection fit from its ``min_photos`` on), the same without the
    fit where it would run, LAP without the prior (``baseline``), then each ``full_extra`` (name, model)
    at every count as the product runs it, then ``extra`` (name, model) rows at one photo."""
    from .config import CollectionFitConfig

    fit = CollectionFitConfig()
    rows = [MediaPipeRow(), PriorRow(1)] + ([PriorRow(max(counts))] if max(counts) > 1 else [])
    rows += [ModelRow(ours, f"LAP with the landmark prior, {k} photo(s)", k, fit=fit) for k in counts]
    rows += [ModelRow(ours, f"  the same without the collection fit, {k} photos", k)
             for k in counts if k >= fit.min_photos]  # fmt: skip
    if baseline is not None:
        rows.append(ModelRow(baseline, "LAP without the prior (lap-noprior), 1 photo", 1))
    rows += [ModelRow(model, f"{name}, {k} photo(s)", k, fit=fit)
             for name, model in full_extra for k in counts]  # fmt: skip
    rows += [ModelRow(model, name, 1) for name, model in extra]
    return rows


def load_row_model(weights: str | None = None, checkpoint: str | None = None, registered: str | None = None):
    """A LAPModel from a weights file (None: the shipped default), a registered id, or a training
    checkpoint (``lap_model.train`` writes one into every run folder)."""
    if checkpoint:
        import json
        from pathlib import Path

        from .config import model_config_from_stored
        from .model import LAPModel
        from .train import CheckpointIO

        state, _, _, meta = CheckpointIO.load(Path(checkpoint))
        model = LAPModel(model_config_from_stored(json.loads(meta["config"])["model"]))
        model.load_state_dict(state)
        return model.eval()
    from .reconstruct import load_model

    if registered:
        from .weights import registry_entry

        weights = str(registry_entry(registered).path)
    return load_model(weights).model


def run_comparison(dataset, ours, baseline=None, counts=(1, 2, 4, 6), extra=(), max_identities=None,
                   full_extra=(), jobs: int = 1):  # fmt: skip
    """The table of :func:`standard_rows` on ``dataset`` (the evaluation format): (summaries, targets)."""
    targets = targets_from_evalset(dataset, max(counts), max_identities)
    rows = standard_rows(ours, baseline, counts, extra, full_extra)
    return compare(targets, rows, jobs=jobs), len(targets)

"""How much could any multi-photo aggregation improve the target's depth?  An oracle bound.

    python research/aggregation_bound.py runs/testset/synthetic_heldout
    python research/aggregation_bound.py runs/testset/synthetic_heldout --max-identities 10
    python research/aggregation_bound.py runs/testset/synthetic_heldout --issue-rows  # + lap-eval's rows

The set must be a synthetic held-out set written by ``scripts/make_testset.py``: its manifest names
the generator's seed, size and difficulty, and identity folder ``id<index>`` is ``SyntheticFaces``
identity ``index`` (``heldout_index(k)``), so each identity's ground truth can be regenerated (the
script checks the regenerated poses against the manifest and one photo's depth against the disk).

LAP splits the target's depth into an ID part, the canonical depth d_c aggregated over the photos
(``LAPOutput.canon_depth``, model units, the canonical camera of the renderer), and the rest: the
target's predicted view and the personalisation of d_c to the target photo.  Aggregation can only
change d_c; the oracle rows put the ground truth there and keep the rest.  The true d_c is the
identity's neutral canonical depth (``Identity.canonical_depth``: the same camera, units and framing
rule; NaN off the face, continued there as the landmark prior is, with the renderer's border).
All rows are scored by :func:`lap_model.compare.compare`, on the same pixels of the same targets:

* (a) the model at 1 photo, (b) at 6 photos (:class:`lap_model.compare.ModelRow`, the shipped model);
  (a0) at 1 photo without personalisation (how much the model's own personalisation gives).
* (c) oracle: d_c := the true d_c inside the model's forward pass (its ``aggregate`` swapped for this
  call), rendered from the model's predicted target view; no personalisation.
* (d) as (c), through the model's own personalisation (the depth refiner takes d_c and the target
  photo; the shipped model has no target guide, and the view is per photo, so (c) and (d) do not
  depend on the set: one photo is fed).
* (c*), (d*): as (c), (d) with the true d_c first turned into the model's canonical frame of that
  identity: the model's frame follows the landmark framing, not the generator's, and is tilted by a
  few degrees per identity.  The tilt is the mean rotation R_m^T R_g (model view^-1 o true view)
  over the identity's photos, one per identity as d_c is; only the rotation is kept (translation
  errors are per photo; averaging them made it worse).  The render composes it with the model's
  view.  A perfect aggregator of *this* model answers in its own frame, so these are the fairer bound.
* (e) the true d_c rendered from the true view (pose and translation the generator drew): what is
  left is the target's expression and the discretisation, which no ID depth removes.
* (f) (``--fit-steps``, 0 to skip) the best *shared* d_c in hindsight: per identity, the true d_c
  plus a smooth correction fitted by gradient descent to that identity's own target depths, seen
  from the model's views as in (c*); no personalisation.  No shared d_c seen from these views beats
  the true optimum of this fit; the fit is local and smooth (so not quite that optimum), and it is
  fitted on the pixels it is scored on (so optimistic, and it may absorb the identity's mean
  expression and the view net's biases).

``--issue-rows`` adds ``lap-eval --compare``'s other rows so that the shared pixels include theirs.
``--true-view-rows`` adds (g1), (g6): the model at 1 and 6 photos with every photo's view replaced by
its true pose in the model's frame (as (c*)), i.e. with views consistent across the set.

Sanity check (printed first): row (e) against the target's depth re-rendered by the generator with a
neutral expression should be near zero (it checks the frame, units and pose convention).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lap_model import metrics
from lap_model.compare import (
    ModelRow,
    Target,
    compare,
    load_row_model,
    target_face_depth,
    targets_from_evalset,
)
from lap_model.config import RendererConfig, SyntheticConfig
from lap_model.inference.face_region import canonical_face_mask
from lap_model.model import apply_border
from lap_model.prior import extend_prior, inputs_for, rotation_to_euler_deg
from lap_model.renderer import view_to_rt, warp_canonical
from lap_model.renderer.warp import sample_canonical

PHOTOS = 6


@dataclass(frozen=True)
class Truth:
    """What the generator drew for one photo."""

    index: int  # SyntheticFaces identity index
    photo_id: int
    rotation_deg: np.ndarray  # (3,) pitch, yaw, roll
    translation: np.ndarray  # (3,)
    expression: np.ndarray  # (5,)


def true_cfg() -> RendererConfig:
    """The renderer config whose raw view is (pitch, yaw, roll in degrees, tx, ty, tz)."""
    return RendererConfig().in_view_units()


def raw_true_view(truth: Truth) -> torch.Tensor:
    return torch.tensor([[*truth.rotation_deg, *truth.translation]], dtype=torch.float32)


class GroundTruth:
    """The generator behind a held-out set, and each identity's canonical depth in model form."""

    def __init__(self, dataset: Path):
        from lap_model.data.synthetic import SyntheticFaces

        manifest = json.loads((Path(dataset) / "manifest.json").read_text())
        if manifest.get("generator") != "lap_model.data.synthetic":
            raise SystemExit(f"{dataset}: not a synthetic held-out set (no generator in its manifest)")
        cfg = dataclasses.replace(SyntheticConfig(), image_size=int(manifest["image_size"]))
        self.faces = SyntheticFaces(cfg, seed=int(manifest["seed"]))
        self.difficulty = float(manifest["difficulty"])
        self.records = {(r["identity"], r["name"]): r for r in manifest["photos"]}
        self._canonical: dict[int, torch.Tensor] = {}

    def truth(self, identity: str, name: str) -> Truth:
        from lap_model.data.synthetic import sample_photo_params

        record = self.records[(identity, name)]
        index = int(identity.removeprefix("id"))
        params = sample_photo_params(self.faces.photo_generators(index, record["photo_id"]), self.difficulty)
        if not np.allclose(params.rotation_deg, record["pose_deg"], atol=1e-3):
            raise SystemExit(f"{identity}/{name}: the regenerated pose does not match the manifest")
        return Truth(index, record["photo_id"], params.rotation_deg, params.translation,
                     params.expression.as_array())  # fmt: skip

    def canonical(self, index: int) -> torch.Tensor:
        """(1, S, S) the true neutral canonical depth, continued off the face as the landmark prior is
        (:func:`lap_model.prior.extend_prior`), the renderer's border applied: d_c in model form."""
        if index not in self._canonical:
            cfg = RendererConfig()
            gt = self.faces.identity(index).canonical_depth
            face = np.isfinite(gt)
            depth = extend_prior(np.where(face, gt, 0).astype(np.float32), face, cfg)
            self._canonical[index] = apply_border(torch.from_numpy(depth)[None], cfg)
        return self._canonical[index]

    def canonical_mask(self, index: int) -> torch.Tensor:
        return torch.from_numpy(self.faces.identity(index).canonical_mask.astype(np.float32))[None, None]


def load_targets(dataset: Path, truth: GroundTruth, max_identities: int | None) -> list[Target]:
    """:func:`targets_from_evalset`'s targets (same order), each given ``.truth`` (a :class:`Truth`)."""
    from lap_model.data.evalset import group_by_identity as _group_by_identity
    from lap_model.data.evalset import read_evalset

    targets = targets_from_evalset(dataset, PHOTOS, max_identities)
    groups = _group_by_identity(read_evalset(dataset))
    samples = [s for ident in sorted(groups)[:max_identities] for s in groups[ident]]
    if len(samples) != len(targets):
        raise SystemExit(f"{len(samples)} photos but {len(targets)} targets")
    for target, sample in zip(targets, samples, strict=True):
        if not np.array_equal(target.gt_depth, sample.depth, equal_nan=True):
            raise SystemExit(f"{sample.path}: target order does not follow the photos")
        target.truth = truth.truth(sample.identity, sample.name)
    return targets


def render_face(
    depth: torch.Tensor, view: torch.Tensor, cfg: RendererConfig, face: torch.Tensor, size: int
) -> tuple[np.ndarray, np.ndarray]:
    """A canonical depth (1, S, S) seen from ``view`` (1, 6) as the model renders its target: (view
    depth (size, size), cover: hit by the mesh and inside the canonical ``face`` (1, 1, S, S) seen)."""
    _, hit, view_depth = warp_canonical(face.to(depth), depth, view, cfg, size)
    rotation, translation = view_to_rt(view, cfg)
    seen, _ = sample_canonical(face.to(depth), view_depth, hit, rotation, translation, cfg)
    return view_depth[0].numpy(), (hit[0] & (seen[0, 0] > 0.5)).numpy()


def compose(view: torch.Tensor, cfg: RendererConfig, rotation: np.ndarray) -> torch.Tensor:
    """The raw view (of :func:`true_cfg`) of ``view`` after the canonical rotation ``rotation`` (3, 3)
    about the rotation centre: p -> R_v (R (p - o)) + o + T_v."""
    r_v, t_v = view_to_rt(view, cfg)
    angles = rotation_to_euler_deg(r_v[0].double().numpy() @ rotation)
    return torch.tensor([[*angles, *t_v[0].tolist()]], dtype=torch.float32)


class OracleRow:
    """The model on the target photo with its canonical depth d_c replaced by the truth's, then
    rendered from the model's predicted view of the target.

    ``rotations`` (identity index -> (3, 3)): the true d_c is first turned into the model's
    canonical frame of that identity (rows (c*) and (d*) of the module docstring)."""

    def __init__(self, model, truth: GroundTruth, name: str, personalize: bool, rotations=None):
        self.model, self.truth, self.name = model.eval(), truth, name
        self.personalize, self.rotations = personalize, rotations
        self.face = torch.from_numpy(canonical_face_mask(64).astype(np.float32))[None, None]

    @torch.no_grad()
    def predict(self, target: Target):
        from lap_model.metrics import network_input as _to_tensor

        depth = self.truth.canonical(target.truth.index)
        original = self.model.aggregate

        def swapped(*args, **kwargs):
            albedo, predicted, weights_a, weights_d = original(*args, **kwargs)
            return albedo, depth.to(predicted).expand_as(predicted), weights_a, weights_d

        photos, size = _to_tensor(target.images[0])[None, None], target.gt_depth.shape[0]
        prior = inputs_for(target.landmarks[:1], target.images[0].shape[0], self.model.cfg.renderer)
        self.model.aggregate = swapped  # an instance attribute shadows the method for this call only
        try:
            out = self.model(photos, resolution=64, personalize=self.personalize, render_set=False,
                             prior=prior)  # fmt: skip
        finally:
            del self.model.aggregate
        if self.rotations is None:  # the model's own render of the target, cut as ModelRow cuts it
            return target_face_depth(out, self.model.cfg, size)
        view = compose(out.target_view, self.model.cfg.renderer, self.rotations[target.truth.index])
        return render_face(out.target_depth, view, true_cfg(), self.face, size)


class TrueViewRow:
    """Row (e): the true canonical depth seen from the true view (no model), cut by the true face."""

    def __init__(self, truth: GroundTruth, name: str = "(e) true d_c, true view"):
        self.truth, self.name = truth, name

    @torch.no_grad()
    def predict(self, target: Target):
        t = target.truth
        face = self.truth.canonical_mask(t.index)
        return render_face(self.truth.canonical(t.index), raw_true_view(t), true_cfg(), face,
                           target.gt_depth.shape[0])  # fmt: skip


@torch.no_grad()
def predicted_view(model, target: Target) -> torch.Tensor:
    """(1, 6) the model's raw view of the target photo (a set of one; the view is per photo)."""
    from lap_model.metrics import network_input as _to_tensor

    photos = _to_tensor(target.images[0])[None, None]
    prior = inputs_for(target.landmarks[:1], target.images[0].shape[0], model.cfg.renderer)
    return model(photos, resolution=64, personalize=False, render_set=False, prior=prior).target_view


def frame_rotations(model, targets: list[Target]) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """Per identity, the mean rotation R_m^T R_g (model view^-1 o true view, about the rotation
    centre) over its photos: the tilt of the model's canonical frame; and every photo's (pitch, yaw,
    roll deg, tx, ty) error of the model's view (the model has no z translation)."""
    rc = model.cfg.renderer
    scale = np.array([rc.xyz_rotation_range_deg] * 3 + [rc.xy_translation_range] * 2)
    rotations: dict[int, list] = {}
    errors = []
    for target in targets:
        view = predicted_view(model, target)
        r_m, _ = view_to_rt(view, rc)
        r_g, _ = view_to_rt(raw_true_view(target.truth), true_cfg())
        rotations.setdefault(target.truth.index, []).append((r_m[0].T @ r_g[0]).double().numpy())
        true = np.r_[target.truth.rotation_deg, target.truth.translation[:2]]
        errors.append(view[0, :5].double().numpy() * scale - true)
    means = {}
    for index, matrices in rotations.items():
        u, _, vt = np.linalg.svd(np.mean(matrices, axis=0))  # the chordal mean, back onto SO(3)
        means[index] = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    return means, np.array(errors)


def surrogate(depth: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """SIDE (x1e-2) and MAD (deg) of one (1, S, S) depth, as lap_model.metrics computes them but with
    gradients everywhere (the angle by atan2, the root with an epsilon)."""
    d = (torch.log(depth) - torch.log(gt))[mask]
    side = torch.sqrt(((d - d.mean()) ** 2).mean() + 1e-12) / metrics.SIDE_TABLE_UNIT
    fov = RendererConfig().fov_deg
    n1 = torch.nan_to_num(metrics.normals_from_depth(depth, fov))[mask]
    n2 = torch.nan_to_num(metrics.normals_from_depth(gt, fov))[mask]
    sine = torch.linalg.vector_norm(torch.linalg.cross(n1, n2, dim=-1), dim=-1)
    return side, torch.rad2deg(torch.atan2(sine + 1e-9, (n1 * n2).sum(-1))).mean()


def fit_canonical(start: torch.Tensor, views: list, gts: list, steps: int) -> torch.Tensor:
    """The shared d_c that best explains an identity's target depths ``gts`` (1, S, S; NaN off the face)
    seen from ``views`` (raw views of :func:`true_cfg`): ``start`` plus a smooth (16 x 16, bicubic)
    correction, Adam on SIDE / 0.4 + MAD / 11 (about row (a)'s scale) over the photos."""
    cfg, size = true_cfg(), start.shape[-1]
    masks = [metrics.evaluation_mask(g) for g in gts]
    gts = [torch.nan_to_num(g, nan=1.0) for g in gts]
    coarse = torch.zeros(1, 1, 16, 16, requires_grad=True)
    optimiser = torch.optim.Adam([coarse], lr=1e-4)
    ones = torch.ones(1, 1, size, size)
    depth = start
    for _ in range(steps):
        fine = torch.nn.functional.interpolate(coarse, size=(size, size), mode="bicubic", align_corners=True)
        depth = start + fine[:, 0]
        loss = 0.0
        for view, gt, mask in zip(views, gts, masks, strict=True):
            _, hit, view_depth = warp_canonical(ones, depth, view, cfg)
            keep = mask & metrics.erode_mask(hit, 1)
            if bool(keep.any()):
                side, mad = surrogate(view_depth, gt, keep)
                loss = loss + (side / 0.4 + mad / 11.0) / len(views)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return depth.detach()


class FittedRow:
    """Row (f): per identity, the best shared d_c in hindsight (:func:`fit_canonical` on the identity's
    own targets, from the true d_c), rendered from the model's view composed with the frame rotation
    of (c*); no personalisation.  An optimistic bound: it is fitted on the pixels it is scored on."""

    def __init__(self, model, truth: GroundTruth, rotations: dict, targets: list[Target], steps: int):
        self.truth, self.name = truth, f"(f) best shared d_c fitted in hindsight ({steps} steps), model view"
        self.face = torch.from_numpy(canonical_face_mask(64).astype(np.float32))[None, None]
        rc = model.cfg.renderer
        self.views = {id(t): compose(predicted_view(model, t), rc, rotations[t.truth.index]) for t in targets}
        self.depth = {}
        for index in sorted({t.truth.index for t in targets}):
            own = [t for t in targets if t.truth.index == index]
            gts = [torch.from_numpy(t.gt_depth)[None] for t in own]
            self.depth[index] = fit_canonical(
                truth.canonical(index), [self.views[id(t)] for t in own], gts, steps
            )

    @torch.no_grad()
    def predict(self, target: Target):
        depth, view = self.depth[target.truth.index], self.views[id(target)]
        return render_face(depth, view, true_cfg(), self.face, target.gt_depth.shape[0])


class TrueViewsModelRow(ModelRow):
    """Rows (g1), (g6) (``--true-view-rows``): the model itself at 1 or 6 photos (a :class:`ModelRow`),
    every photo's view replaced by its true pose turned into the model's canonical frame of the
    identity (as (c*)): views that are consistent across the set.  Does aggregation help once the
    views agree?"""

    def __init__(self, model, rotations: dict, targets: list[Target], photos: int):
        super().__init__(model, f"(g{photos}) LAP, {photos} photo(s), true views in the model frame", photos)
        self.rotations = rotations
        by_identity: dict[int, list] = {}
        for t in targets:
            by_identity.setdefault(t.truth.index, []).append(t.truth)
        # the set of target t is the next photos of its identity, cyclic (targets_from_evalset)
        self.sets = {}
        for t in targets:
            own = by_identity[t.truth.index]
            start = own.index(t.truth)
            self.sets[id(t)] = [own[(start + k) % len(own)] for k in range(min(photos, len(own)))]

    def _raw(self, truth: Truth, rotation: np.ndarray) -> np.ndarray:
        rc = self.model.cfg.renderer
        v = compose(raw_true_view(truth), true_cfg(), rotation.T)[0].numpy()
        raw = [*(v[:3] / rc.xyz_rotation_range_deg), *(v[3:5] / rc.xy_translation_range), 0.0]
        return np.clip(np.array(raw, np.float32), -1.0, 1.0)

    def predict(self, target: Target):
        rotation = self.rotations[target.truth.index]
        views = torch.from_numpy(np.stack([self._raw(t, rotation) for t in self.sets[id(target)]]))[None]
        self.model._views = lambda *args, **kwargs: views  # shadows the method for this call only
        try:
            return super().predict(target)
        finally:
            del self.model._views


def neutral_view_depth(truth: GroundTruth, t: Truth, size: int) -> np.ndarray:
    """The photo's depth as the generator would render it with a neutral expression."""
    from lap_model.camera import view_transform
    from lap_model.data.render import render_head

    identity = truth.faces.identity(t.index)
    cam = view_transform(identity.canonical_vertices(), t.rotation_deg, t.translation)
    n = truth.faces.cfg.supersample
    return render_head(identity.look, cam, None, np.zeros((size * n, size * n, 3)), size, n).depth


def sanity_check(truth: GroundTruth, targets: list[Target], count: int) -> dict:
    """Row (e) against the neutral re-render (should be ~0), on the first ``count`` targets; and the
    regenerated photo depth of the first target against the one on disk (the id mapping)."""
    row, side, mad = TrueViewRow(truth), [], []
    for target in targets[:count]:
        size = target.gt_depth.shape[0]
        neutral = torch.from_numpy(neutral_view_depth(truth, target.truth, size).astype(np.float32))[None]
        depth, cover = row.predict(target)
        mask = metrics.evaluation_mask(neutral, torch.from_numpy(cover)[None])
        d = torch.from_numpy(np.nan_to_num(depth, nan=1.0).astype(np.float32))[None]
        side.append(float(metrics.side(d, neutral, mask)[0]) / metrics.SIDE_TABLE_UNIT)
        mad.append(float(metrics.mad(d, neutral, mask, RendererConfig().fov_deg)[0]))
    first = targets[0].truth
    photo = truth.faces.render_photo(first.index, first.photo_id, truth.difficulty)
    gap = float(np.nanmax(np.abs(photo.depth_view - targets[0].gt_depth)))
    same_face = bool(np.array_equal(np.isfinite(photo.depth_view), np.isfinite(targets[0].gt_depth)))
    return {"count": len(side), "side": float(np.mean(side)), "side_max": float(np.max(side)),
            "mad": float(np.mean(mad)), "mad_max": float(np.max(mad)), "photo_depth_gap": gap,
            "photo_same_face": same_face}  # fmt: skip


def build_rows(model, truth: GroundTruth, rotations, issue_rows: bool = False, fitted=None) -> list:
    """Rows (a) .. (e), then (f) when ``fitted``; with ``issue_rows``, also ``lap-eval --compare``'s
    other rows (MediaPipe, the prior alone, LAP at 2 and 4 photos, lap-noprior), which then cut the
    shared pixels as there."""
    extra = []
    if issue_rows:
        from lap_model.compare import MediaPipeRow, PriorRow

        extra = [MediaPipeRow(), PriorRow(1), PriorRow(PHOTOS)]
        extra += [ModelRow(model, f"LAP, {k} photos", k) for k in (2, 4)]
        extra.append(ModelRow(load_row_model(registered="lap-noprior"), "lap-noprior, 1 photo", 1))
    return [
        ModelRow(model, "(a) LAP, 1 photo", 1),
        ModelRow(model, f"(b) LAP, {PHOTOS} photos", PHOTOS),
        ModelRow(model, "(a0) LAP, 1 photo, no personalisation", 1, personalize=False),
        OracleRow(model, truth, "(c) true d_c, model view, no personalisation", personalize=False),
        OracleRow(model, truth, "(d) true d_c, model view, model personalisation", personalize=True),
        OracleRow(model, truth, "(c*) true d_c in the model frame, model view, no pers.", False, rotations),
        OracleRow(model, truth, "(d*) true d_c in the model frame, model view, model pers.", True, rotations),
        TrueViewRow(truth),
        *([fitted] if fitted is not None else []),
        *extra,
    ]


def format_rows(summaries: list[dict], n_targets: int) -> str:
    base_side, base_mad = summaries[0]["side_x1e2"][0], summaries[0]["mad_deg"][0]
    lines = [
        f"{n_targets} targets; every row scored on the same pixels (lap_model.compare.compare)",
        "| row | SIDE (x1e-2) | MAD (deg) | SIDE / (a) | MAD / (a) | coverage | scored |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        side, mad = s["side_x1e2"], s["mad_deg"]
        lines.append(f"| {s['name']} | {side[0]:.3f} ± {side[1]:.3f} | {mad[0]:.2f} ± {mad[1]:.2f} | "
                     f"{side[0] / base_side:.3f} | {mad[0] / base_mad:.3f} | {s['coverage']:.1%} | "
                     f"{s['count']} |")  # fmt: skip
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path, help="a synthetic held-out set (scripts/make_testset.py)")
    parser.add_argument("--max-identities", type=int, default=None, help="the first N identities only")
    parser.add_argument("--weights", default=None, help="a weights file (default: the shipped model)")
    parser.add_argument("--sanity", type=int, default=None, help="targets in the sanity check (default all)")
    issue_help = "add lap-eval --compare's other rows, so (a) and (b) share its pixels"
    parser.add_argument("--issue-rows", action="store_true", help=issue_help)
    parser.add_argument("--fit-steps", type=int, default=150, help="row (f)'s Adam steps (0: no row (f))")
    parser.add_argument("--true-view-rows", action="store_true",
                        help="add rows (g1), (g6) (they narrow the shared pixels)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    model = load_row_model(args.weights)
    truth = GroundTruth(args.dataset)
    targets = load_targets(args.dataset, truth, args.max_identities)
    check = sanity_check(truth, targets, args.sanity or len(targets))
    print(f"sanity: (e) against the neutral re-render, {check['count']} targets: SIDE {check['side']:.4f} "
          f"(max {check['side_max']:.4f}) x1e-2, MAD {check['mad']:.3f} (max {check['mad_max']:.3f}) deg; "
          f"regenerated photo 0 depth vs disk: max |diff| {check['photo_depth_gap']:.2e}, "
          f"same face pixels {check['photo_same_face']}")  # fmt: skip
    rotations, errors = frame_rotations(model, targets)
    print(
        "model view minus true view, mean ± std over photos (pitch, yaw, roll deg; tx, ty): "
        + ", ".join(f"{m:+.4f} ± {s:.4f}" for m, s in zip(errors.mean(0), errors.std(0), strict=True))
    )
    fitted = FittedRow(model, truth, rotations, targets, args.fit_steps) if args.fit_steps > 0 else None
    rows = build_rows(model, truth, rotations, args.issue_rows, fitted)
    if args.true_view_rows:
        rows += [TrueViewsModelRow(model, rotations, targets, k) for k in (1, PHOTOS)]
    print(format_rows(compare(targets, rows), len(targets)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

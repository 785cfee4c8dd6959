"""The objective of LAP: a stage's forward and loss terms, shared by training and per-subject refinement.

A stage's objective is :func:`stage_forward` (the model run as the stage needs it) followed by
:func:`stage_objective` (the stage's loss terms from :mod:`lap_model.losses`, summed).  Training calls
both through :func:`lap_model.training.objective.stage_losses`; per-subject refinement at test time
(:func:`lap_model.inference.refinement.refine_model`) calls them with its own face labels in between,
so that refinement optimises exactly what training did.  It lives beside the losses, on the runtime's
side: the runtime never imports the trainer.
"""

from __future__ import annotations

import torch

from .config import ModelConfig
from .losses import (
    aggregation_loss,
    depth_supervision,
    personalization_loss,
    view_depth_supervision,
    view_supervision,
)


def target_face(batch: dict, size: int):
    """(B, R, R) bool: the target photo's face from its region labels (None without labels)."""
    if "regions" not in batch:
        return None
    face = (batch["regions"][:, 0] > 0).float()[:, None]
    if face.shape[-1] != size:
        face = torch.nn.functional.interpolate(face, size=(size, size), mode="nearest")
    return face[:, 0] > 0.5


def _branches(stage_name: str, single: bool) -> tuple[bool, bool]:
    """(personalize, render_set): which branches a stage trains (single-image LAP has no refiners)."""
    personalize = not single and stage_name != "aggregate"
    render_set = stage_name != "personalize" or single
    return personalize, render_set


def stage_forward(model, batch: dict, stage_name: str, resolution: int, single: bool = False,
                  target_index: int = 0):  # fmt: skip
    """The model run as stage ``stage_name`` needs it: batch["photos"] (B, N, 3, 64, 64), "set_mask",
    optional "target" (default: the first photo) and "prior"; ``target_index`` the target's photo."""
    personalize, render_set = _branches(stage_name, single)
    return model(
        batch["photos"],
        target_index=target_index,
        set_mask=batch["set_mask"],
        resolution=resolution,
        personalize=personalize,
        render_set=render_set,
        prior=batch.get("prior"),
    )


def stage_objective(out, batch: dict, stage_name: str, model_cfg: ModelConfig, single: bool = False,
                    ds_weight: float = 0.0):  # fmt: skip
    """The stage's loss on ``out``.  Returns (total, {name: float}).

    Labels come from the batch: "regions" (B, N, S, S) for eq. 5 and, unless "target_face" (B, R, R)
    bool is given, the target's face; "canonical_depth" and "depth_view" for the documented
    ground-truth deviations (synthetic data only)."""
    personalize, render_set = _branches(stage_name, single)
    lcfg = model_cfg.loss
    photos = batch["photos"]
    target = batch.get("target", photos[:, 0])
    logs = {}
    total = photos.new_zeros(())
    if render_set:
        regions = batch.get("regions") if lcfg.use_relaxed and not single else None
        agg, terms = aggregation_loss(out, photos, batch["set_mask"], lcfg, regions)
        total = total + agg
        logs.update({f"agg_{k}": float(v.detach()) for k, v in terms.items()})
    if personalize:
        size = out.target_recon.shape[-1]  # the stage's target size
        face = batch["target_face"] if "target_face" in batch else target_face(batch, size)
        per, terms = personalization_loss(out, target, lcfg, face)
        total = total + per
        logs.update({f"per_{k}": float(v.detach()) for k, v in terms.items()})
    total = _supervision(total, out, batch, model_cfg, ds_weight, logs)
    logs["total"] = float(total.detach())
    return total, logs


def _supervision(total, out, batch: dict, model_cfg: ModelConfig, ds_weight: float, logs: dict):
    """``total`` plus the ground-truth depth terms (documented deviations) where the batch has ground
    truth; added one by one onto ``total`` so that the sum rounds as it always did."""
    lcfg, r = model_cfg.loss, model_cfg.renderer
    if ds_weight > 0 and "canonical_depth" in batch:
        ds = depth_supervision(out, batch["canonical_depth"], 0.5 * (r.max_depth - r.min_depth))
        total = total + ds_weight * ds
        logs["depth_sup"] = float(ds.detach())
    view_sup = lcfg.view_depth_supervision or lcfg.view_normal_supervision
    if view_sup and "depth_view" in batch:
        si, normal = view_depth_supervision(out, batch["depth_view"][:, 0], r.fov_deg)
        total = total + lcfg.view_depth_supervision * si + lcfg.view_normal_supervision * normal
        logs["view_si"], logs["view_normal"] = float(si.detach()), float(normal.detach())
    if lcfg.view_supervision and "poses" in batch:
        pose = view_supervision(out, batch["poses"], batch["translations"], batch["set_mask"],
                                r.xyz_rotation_range_deg, r.xy_translation_range)  # fmt: skip
        total = total + lcfg.view_supervision * pose
        logs["view_pose"] = float(pose.detach())
    return total

"""What a training stage optimises, and the same objective for per-subject refinement at test time.

A stage's objective is :func:`stage_forward` (the model run as the stage needs it) followed by
:func:`stage_objective` (the stage's loss terms from :mod:`lap_model.losses`, summed).  Training calls
both through :func:`stage_losses`; :func:`lap_model.reconstruct.refine_model` calls them with its own
face labels in between, so that refinement optimises exactly what training did.
"""

from __future__ import annotations

import math

import torch

from ..config import Config, ModelConfig, StageConfig
from ..losses import (
    aggregation_loss,
    depth_supervision,
    personalization_loss,
    set_view_depth_supervision,
    view_depth_supervision,
    view_supervision,
)


def stage_difficulty(stage: StageConfig, step: int, curriculum: bool) -> float:
    """The curriculum walks linearly from the stage's start difficulty to its end; without it, always hard."""
    if not curriculum:
        return stage.difficulty_end if stage.difficulty_end > 0 else 1.0
    t = min(1.0, step / max(1, stage.steps - 1))
    return stage.difficulty_start + t * (stage.difficulty_end - stage.difficulty_start)


def depth_supervision_weight(cfg: Config, stage_index: int, step: int) -> float:
    """Documented deviation: ground-truth depth guides the easy end of stage 1, fading to its end value."""
    loss = cfg.model.loss
    if stage_index > 0:
        return loss.depth_supervision_end
    stage = cfg.train.stages[0]
    t = min(1.0, step / max(1, stage.steps - 1))
    # cosine fade: strong at the easy start, gone (or at the floor) once the curriculum is hard
    return loss.depth_supervision_end + (loss.depth_supervision_start - loss.depth_supervision_end) * 0.5 * (
        1 + math.cos(math.pi * t)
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
    set_sup = lcfg.set_view_depth_supervision or lcfg.set_view_normal_supervision
    if set_sup and "depth_view" in batch:
        si, normal = set_view_depth_supervision(out, batch["depth_view"], batch["set_mask"], r)
        total = total + lcfg.set_view_depth_supervision * si + lcfg.set_view_normal_supervision * normal
        logs["set_si"], logs["set_normal"] = float(si.detach()), float(normal.detach())
    if lcfg.view_supervision and "poses" in batch:
        pose = view_supervision(out, batch["poses"], batch["translations"], batch["set_mask"],
                                r.xyz_rotation_range_deg, r.xy_translation_range)  # fmt: skip
        total = total + lcfg.view_supervision * pose
        logs["view_pose"] = float(pose.detach())
    return total


def stage_losses(model, batch: dict, stage: StageConfig, cfg: Config, ds_weight: float):
    """One forward and the stage's objective.  Returns (total, {name: float}, output)."""
    single = cfg.train.single_image
    out = stage_forward(model, batch, stage.name, stage.target_size, single)
    total, logs = stage_objective(out, batch, stage.name, cfg.model, single, ds_weight)
    return total, logs, out


def _resize_maps(x: torch.Tensor, size: int, mode: str) -> torch.Tensor:
    """Resize the two trailing (map) dimensions of any (..., S, S) tensor, keeping its dtype."""
    lead = x.shape[:-2]
    flat = x.reshape(-1, 1, *x.shape[-2:]).float()
    kwargs = {"antialias": True, "align_corners": False} if mode == "bilinear" else {}
    out = torch.nn.functional.interpolate(flat, size=(size, size), mode=mode, **kwargs)
    return out.to(x.dtype).reshape(*lead, size, size)


def prepare_batch(batch: dict, target_size: int, device) -> dict:
    """Move a source batch to ``device``; photos larger than 64 px give the target at ``target_size``
    and every map of the photos' size follows them down to 64 px (the aggregation nets see 64 px):
    the photos antialiased, labels and ground truth by nearest neighbour."""
    batch = {k: (v.to(device) if torch.is_tensor(v) or hasattr(v, "photo_depth") else v)
             for k, v in batch.items()}  # fmt: skip
    size = batch["photos"].shape[-1]
    if size == 64 and target_size == 64:
        return batch
    target = batch["photos"][:, 0]
    batch["target"] = target if size == target_size else _resize_maps(target, target_size, "bilinear")
    if size != 64:
        maps = [k for k, v in batch.items() if torch.is_tensor(v) and v.shape[-2:] == (size, size)]
        for key in (k for k in maps if k != "target"):
            batch[key] = _resize_maps(batch[key], 64, "bilinear" if key == "photos" else "nearest")
    return batch

"""What a training stage optimises: its difficulty, the depth supervision's fade, its batch, its loss.

The objective itself (:func:`stage_forward`, :func:`stage_objective`) lives in :mod:`lap_model.objective`,
beside the losses, since per-subject refinement at test time optimises it too; :func:`stage_losses` is
training's one call of both.
"""

from __future__ import annotations

import math

import torch

from ..config import Config, StageConfig
from ..objective import stage_forward, stage_objective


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

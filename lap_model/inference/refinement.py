"""Per-subject refinement: a copy of the model fine-tuned on the photos with training's own objective
(:mod:`lap_model.objective`)."""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
import torch

from .. import objective
from ..config import ModelConfig, ReconstructOptions
from ..errors import LapError
from .loading import LoadedModel
from .progress import Steps as _Steps

DEFAULT_REFINE_LR = ReconstructOptions.refine_lr  # the training learning rate


# ---------------------------------------------------------------------------------------------------
# Per-subject refinement


def prior_labels(out, config: ModelConfig, resolution: int):
    """Face labels for unlabelled photos: the canonical face prior seen from each photo's predicted view.

    Returns (regions (B, N, 64, 64) uint8 in {0, 1}, target face (B, R, R) bool); no gradient.
    """
    from ..renderer import warp_canonical
    from .face_region import canonical_face_mask

    with torch.no_grad():
        b, n = out.view.shape[:2]
        prior = torch.from_numpy(canonical_face_mask(64).astype(np.float32)).to(out.canon_depth)
        depth = out.canon_depth[:, None].expand(b, n, 64, 64).flatten(0, 1)
        seen, _, _ = warp_canonical(prior.expand(b * n, 1, 64, 64), depth, out.view.flatten(0, 1), config.renderer)  # noqa: E501
        regions = (seen[:, 0] > 0.5).view(b, n, 64, 64).to(torch.uint8)
        prior_r = torch.from_numpy(canonical_face_mask(resolution).astype(np.float32)).to(out.target_depth)
        seen_t, _, _ = warp_canonical(prior_r.expand(b, 1, resolution, resolution), out.target_depth,
                                      out.target_view, config.renderer)
    return regions, seen_t[:, 0] > 0.5


def refine_model(
    loaded: LoadedModel,
    photos: torch.Tensor,
    targets: Sequence[torch.Tensor],
    steps: int,
    resolution: int,
    lr: float = DEFAULT_REFINE_LR,
    steps_report: _Steps | None = None,
    span: tuple[float, float] = (0.0, 1.0),
    prior=None,
) -> LoadedModel:
    """A copy of the model fine-tuned on these photos for ``steps`` Adam steps of training's joint-stage
    objective (:mod:`lap_model.objective`), the face labels taken from the face prior.

    Step k takes photo k mod N as the target, so every photo is personalised against.  The
    original model is left untouched.
    """
    model = copy.deepcopy(loaded.model).train()
    optimiser = torch.optim.Adam(model.parameters(), lr=lr)
    count = photos.shape[1]
    set_mask = torch.ones(photos.shape[:2], dtype=torch.bool, device=photos.device)
    for step in range(steps):
        if steps_report is not None:
            fraction = span[0] + (span[1] - span[0]) * step / steps
            steps_report.report(fraction, f"refining on the photos: step {step + 1}/{steps}")
        index = step % count
        batch = {"photos": photos, "set_mask": set_mask, "target": targets[index], "prior": prior}
        out = objective.stage_forward(model, batch, "joint", resolution, target_index=index)
        batch["regions"], batch["target_face"] = prior_labels(out, loaded.config, resolution)
        loss, _ = objective.stage_objective(out, batch, "joint", loaded.config)
        if not torch.isfinite(loss):
            raise LapError(f"per-subject refinement diverged at step {step + 1} (loss {float(loss)})")
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
    model.eval()
    return LoadedModel(model, loaded.config, loaded.model_id, f"{loaded.version}+refined{steps}", loaded.path)



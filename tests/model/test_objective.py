"""Training and per-subject refinement optimise one objective (lap_model.objective)."""

import copy

import pytest
import torch

from lap_model import objective, reconstruct
from lap_model.config import Config, ModelConfig, StageConfig, from_dict
from lap_model.inference.refinement import prior_labels
from lap_model.model import LAPModel
from lap_model.training.objective import stage_losses


def _model(prior: str) -> LAPModel:
    torch.manual_seed(0)
    net = {"nf": 8, "zdim": 16, "agg_channels": 16, "target_sizes": [64]}
    return LAPModel(from_dict({"network": net, "prior": prior}, ModelConfig))


@pytest.mark.parametrize("prior", ["none", "landmarks"])
def test_refinement_loss_is_the_training_joint_stage_loss(prior, monkeypatch):
    model = _model(prior)
    g = torch.Generator().manual_seed(1)
    photos = torch.rand(1, 3, 3, 64, 64, generator=g) * 2 - 1
    targets = [photos[:, i] for i in range(3)]
    seen = []
    real = objective.stage_objective

    def spy(*args, **kwargs):
        total, logs = real(*args, **kwargs)
        seen.append(float(total.detach()))
        return total, logs

    monkeypatch.setattr(objective, "stage_objective", spy)
    loaded = reconstruct.wrap_model(copy.deepcopy(model))
    reconstruct.refine_model(loaded, photos, targets, steps=1, resolution=64)
    monkeypatch.undo()

    # the same first step as training would take it: a joint stage, the face prior's labels
    model.train()
    batch = {"photos": photos, "set_mask": torch.ones(1, 3, dtype=torch.bool), "target": targets[0]}
    with torch.no_grad():
        out = model(photos, resolution=64)
        batch["regions"], batch["target_face"] = prior_labels(out, model.cfg, 64)
    cfg = Config(model=model.cfg)
    total, logs, _ = stage_losses(model, batch, StageConfig(name="joint", target_size=64), cfg, 0.0)
    assert seen == [float(total.detach())] and set(logs) >= {"agg_photo", "per_photo", "total"}

"""Start a run from another run's weights under a changed architecture (new inputs start at zero).

    python scripts/graft_run.py runs/prior_v5 configs/ship_prior_pixel_start.json runs/prior_v6
    lap-train --config configs/ship_prior_pixel_start.json --out runs/prior_v6 --stop-at-step 325

The source is a run folder (its checkpoint) or a weights file (``.safetensors``, checked on load), such
as the shipped ``lap_model/weights/lap_default.safetensors``.

Every tensor of the source checkpoint that the new model has is copied; where the new tensor is
larger (an input channel added), the source fills its leading part and the rest keeps the new
model's initialisation (a zero-initialised channel, so the grafted model computes exactly what the
source did).  Tensors the new model lacks (refiners of dropped sizes) are
left out.  Writes ``<out>/checkpoint.safetensors`` at step 0 of the new config's stages.
"""

import sys
from pathlib import Path

import torch

from lap_model.config import load_config
from lap_model.model import LAPModel
from lap_model.train import CHECKPOINT_NAME, CheckpointIO, Progress


def graft(source: dict, model: torch.nn.Module) -> list[str]:
    own = model.state_dict()
    grown = []
    for key, value in source.items():
        if key not in own:
            continue
        if own[key].shape == value.shape:
            own[key] = value
        else:
            lead = tuple(slice(0, n) for n in value.shape)
            own[key][lead] = value
            grown.append(key)
    model.load_state_dict(own)
    return grown


def main(argv=None) -> int:
    src_run, config_path, out = (Path(a) for a in (argv or sys.argv[1:]))
    cfg = load_config(config_path)
    if src_run.suffix == ".safetensors":
        from lap_model.weights import load_model_file

        state, _ = load_model_file(src_run)
    else:
        state, _, _, _ = CheckpointIO.load(src_run / CHECKPOINT_NAME)
    model = LAPModel(cfg.model)
    grown = graft(state, model)
    out.mkdir(parents=True, exist_ok=True)
    optimiser = torch.optim.Adam([torch.zeros(1, requires_grad=True)])
    CheckpointIO.save(out / CHECKPOINT_NAME, model, optimiser, Progress(), cfg)
    print(f"grafted {src_run} into {out}; grown: {grown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Checkpoints (weights, Adam state and progress in one safetensors file) and the exported weights.

Safetensors with the progress in the metadata, so that resuming never unpickles anything.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import torch

from .. import __version__
from ..config import Config, to_dict

CHECKPOINT_NAME = "checkpoint.safetensors"


@dataclass
class Progress:
    stage: int = 0  # index into cfg.train.stages
    step: int = 0  # step within the stage
    global_step: int = 0
    seconds: float = 0.0  # training wall-clock so far, across resumes


class CheckpointIO:
    """Weights + Adam state + progress in one safetensors file (no pickle)."""

    @staticmethod
    def save(path: Path, model, optimizer, progress: Progress, cfg: Config):
        from safetensors.torch import save_file

        tensors = {f"model.{k}": v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
        opt_state = optimizer.state_dict()
        for pid, state in opt_state["state"].items():
            for name, value in state.items():
                t = value if torch.is_tensor(value) else torch.tensor(value)
                tensors[f"opt.{pid}.{name}"] = t.detach().cpu().contiguous()
        meta = {
            "progress": json.dumps(progress.__dict__),
            "config": json.dumps(to_dict(cfg)),
            "package_version": __version__,
            "param_groups": json.dumps(
                [{k: v for k, v in g.items() if k != "params"} for g in opt_state["param_groups"]]
            ),
        }
        tmp = path.with_suffix(".tmp")
        save_file(tensors, str(tmp), metadata=meta)
        os.replace(tmp, path)  # a crash mid-write leaves the previous checkpoint whole

    @staticmethod
    def load(path: Path):
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata()
            tensors = {k: f.get_tensor(k) for k in f.keys()}
        model_state = {k[6:]: v for k, v in tensors.items() if k.startswith("model.")}
        opt = {}
        for k, v in tensors.items():
            if k.startswith("opt."):
                _, pid, name = k.split(".", 2)
                opt.setdefault(int(pid), {})[name] = v
        return model_state, opt, Progress(**json.loads(meta["progress"])), meta


def resume(path: Path, model) -> tuple[Progress, dict]:
    """Load the checkpoint at ``path`` (if any) into ``model``.  Returns (progress, optimiser state)."""
    if not path.exists():
        return Progress(), {}
    state, opt_state, progress, _ = CheckpointIO.load(path)
    # An ablation may branch from another run's checkpoint with fewer modules (no filtered connection,
    # no injection): extra tensors are dropped, but every tensor this model needs must be there.
    missing, _ = model.load_state_dict(state, strict=False)
    if missing:
        raise ValueError(f"{path}: checkpoint lacks {len(missing)} tensors of this model, e.g. {missing[:3]}")
    return progress, opt_state


def restore_optimizer(optimizer, opt_state: dict):
    if not opt_state:
        return
    sd = optimizer.state_dict()
    sd["state"] = {
        pid: {k: (v if k != "step" else v.float()) for k, v in s.items()} for pid, s in opt_state.items()
    }
    optimizer.load_state_dict(sd)


def empty_optimizer():
    """A stand-in optimiser with no state: a checkpoint between stages stores none, so a resume starts
    the next stage's optimiser fresh."""
    return torch.optim.Adam([torch.zeros(1, requires_grad=True)])


def export_weights(model, cfg: Config, path: Path, progress: Progress, model_id: str = "lap-face"):
    """The inference weights (no optimiser state), stamped through :mod:`lap_model.weights`."""
    from ..weights import save_model_file

    recipe = {"progress": progress.__dict__, "train": to_dict(cfg.train), "synthetic": to_dict(cfg.synthetic)}
    save_model_file(
        path, model.state_dict(), to_dict(cfg.model), recipe=recipe, model_id=model_id, overwrite=True
    )

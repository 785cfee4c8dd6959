"""``lap_model.train``: the training API in one import (and ``python -m lap_model.train``).

The code lives in :mod:`lap_model.training` (loop, objective, checkpoint, logging); this module
re-exports its public names so that scripts, tests and ``torchrun -m lap_model.train`` keep working.
"""

from __future__ import annotations

import sys

from .objective import stage_forward, stage_objective, target_face
from .training.checkpoint import (
    CHECKPOINT_NAME,
    CheckpointIO,
    Progress,
    empty_optimizer,
    export_weights,
    restore_optimizer,
    resume,
)
from .training.logging import StageBar, TrainLog, save_samples
from .training.loop import is_main, main, make_source, setup_distributed, train, trainable
from .training.objective import depth_supervision_weight, prepare_batch, stage_difficulty, stage_losses

__all__ = [
    "CHECKPOINT_NAME",
    "CheckpointIO",
    "Progress",
    "StageBar",
    "TrainLog",
    "depth_supervision_weight",
    "empty_optimizer",
    "export_weights",
    "is_main",
    "main",
    "make_source",
    "prepare_batch",
    "restore_optimizer",
    "resume",
    "save_samples",
    "setup_distributed",
    "stage_difficulty",
    "stage_forward",
    "stage_losses",
    "stage_objective",
    "target_face",
    "train",
    "trainable",
]

if __name__ == "__main__":
    sys.exit(main())

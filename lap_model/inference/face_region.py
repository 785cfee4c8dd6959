"""Where the face lies in the canonical frame: the region the mesh keeps and the texture fills.

(Inference's face region; not to be confused with the landmark *shape* prior of :mod:`lap_model.prior`.)

The model predicts depth for the whole canonical grid (hair, wall and all); the canonical frame is
fixed by the training framing (docs/data.md), so the face occupies the same region of it for every
person.  The asset is the mean face mask of synthetic identities' canonical views (frontal, neutral),
made by ``python -m lap_model.data.face_prior`` and shipped as ``assets/canonical_face_prior.npy``.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

ASSET = Path(__file__).parents[1] / "data" / "assets" / "canonical_face_prior.npy"


@lru_cache(maxsize=4)
def canonical_face_mask(size: int = 64, threshold: float = 0.5) -> np.ndarray:
    """(size, size) bool: pixels of the canonical frame that are face for most people."""
    prior = np.load(ASSET)
    if size != prior.shape[0]:
        from PIL import Image

        prior = np.asarray(Image.fromarray(prior).resize((size, size), Image.BILINEAR))
    return prior >= threshold


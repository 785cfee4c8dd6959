"""The canonical face region's asset: the mean face mask of synthetic identities' canonical views.

``python -m lap_model.data.face_prior`` writes ``assets/canonical_face_prior.npy``, which the runtime
reads (:func:`lap_model.inference.face_region.canonical_face_mask`); the generator stays out of it.
"""

from __future__ import annotations

import numpy as np

from ..inference.face_region import ASSET
from .synthetic import SyntheticFaces


def build_face_prior(identities: int = 200, seed: int = 0) -> np.ndarray:
    """Mean canonical face mask (64, 64) float32 in [0, 1] over ``identities`` synthetic people."""
    faces = SyntheticFaces(seed=seed)
    masks = [faces.identity(i).canonical_mask.astype(np.float32) for i in range(identities)]
    return np.mean(masks, axis=0).astype(np.float32)


if __name__ == "__main__":
    np.save(ASSET, build_face_prior())
    print(f"wrote {ASSET}")

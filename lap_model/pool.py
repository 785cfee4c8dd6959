"""A growing pool of synthetic collections, so training is not bound by the generator's speed.

Rendering a collection of six 64 px photos takes about 0.35 s on one core here, while a training
step wants about 20 photos.  The pool renders a few new identities every step (at the current
curriculum difficulty) and draws each batch from identities of nearby difficulty, each with a
random subset of its photos.  Diversity grows with training time while the cost per step stays
bounded.  Deterministic given the seed and the sequence of calls.
"""

from __future__ import annotations

import numpy as np
import torch

from .data.batch import collate, draw_set_sizes, take_photos
from .landmarker import find_landmarks
from .prior import photo_prior, prior_tensors, set_prior


class GrowingPool:
    """``sample_batch`` with the signature the trainer expects from a source (the keys of
    :mod:`lap_model.data.batch`)."""

    def __init__(
        self,
        faces,
        photos_per_identity: int = 6,
        new_per_step: int = 1,
        initial: int = 24,
        difficulty_window: float = 0.15,
        capacity: int = 20000,
        first_index: int = 0,
        renderer_cfg=None,
    ):
        """``renderer_cfg`` (a RendererConfig) turns the landmark prior on: each photo's MediaPipe
        landmarks are found once, when it is rendered, and its prior is cached beside it."""
        self.faces = faces
        self.renderer_cfg = renderer_cfg
        self.priors: list = []  # per collection: list of lap_model.prior.PhotoPrior, one per photo
        self.k = photos_per_identity
        self.new_per_step = new_per_step
        self.initial = initial
        self.window = difficulty_window
        self.capacity = capacity
        self.collections: list = []  # lap_model.data.synthetic.Collection, oldest first
        self.next_index = first_index

    def _add(self, difficulty: float, rng: np.random.Generator):
        seed = int(rng.integers(0, 2**31))
        collection = self.faces.render_collection(self.next_index, self.k, difficulty, seed)
        self.collections.append(collection)
        if self.renderer_cfg is not None:
            self.priors.append(photo_priors(collection.images, self.renderer_cfg))
        self.next_index += 1
        if len(self.collections) > self.capacity:
            self.collections.pop(0)
            if self.priors:
                self.priors.pop(0)

    def _near(self, difficulty: float) -> np.ndarray:
        d = np.array([c.difficulty for c in self.collections])
        idx = np.flatnonzero(np.abs(d - difficulty) <= self.window)
        if len(idx) < 4:  # not enough nearby yet: the closest ones
            idx = np.argsort(np.abs(d - difficulty))[: max(4, len(idx))]
        return idx

    def sample_batch(
        self, batch_identities: int, set_size_range=(1, 6), difficulty: float = 0.0, rng=None
    ) -> dict:
        """A batch dict as :func:`lap_model.data.batch.collate` makes it (photos in [-1, 1], set_mask,
        regions, canonical_depth with NaN off the face, ...)."""
        rng = rng if rng is not None else np.random.default_rng()
        if not self.collections:
            for _ in range(self.initial):
                self._add(difficulty, rng)
        for _ in range(self.new_per_step):
            self._add(difficulty, rng)
        near = self._near(difficulty)
        picks = rng.choice(near, size=batch_identities, replace=len(near) < batch_identities)
        sizes = np.minimum(draw_set_sizes(rng, batch_identities, set_size_range), self.k)
        ids = [rng.choice(self.k, size=n, replace=False) for n in sizes]
        batch = collate([take_photos(self.collections[i], k) for i, k in zip(picks, ids, strict=True)])
        if self.renderer_cfg is not None:
            sets = [
                set_prior([self.priors[i][j] for j in k], self.renderer_cfg)
                for i, k in zip(picks, ids, strict=True)
            ]
            batch["prior"] = prior_tensors(sets)
            found = np.zeros(batch["set_mask"].shape, bool)
            for row, s in enumerate(sets):
                found[row, : len(s.found)] = s.found
            batch["prior_found"] = torch.from_numpy(found)
        return batch


def photo_priors(images: np.ndarray, renderer_cfg) -> list:
    """The landmark prior of each (S, S, 3) photo; a photo where MediaPipe finds nothing gets the
    mean face (``found`` False)."""
    out = []
    for image in images:
        faces = find_landmarks(image)
        out.append(photo_prior(faces[0] if faces else None, image.shape[0], renderer_cfg))
    return out

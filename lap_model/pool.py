"""A growing pool of synthetic collections, so training is not bound by the generator's speed.

Rendering a collection of six 64 px photos takes about 0.35 s on one core here, while a training
step wants about 20 photos.  The pool renders a few new identities every step (at the current
curriculum difficulty) and draws each batch from identities of nearby difficulty, each with a
random subset of its photos.  Diversity grows with training time while the cost per step stays
bounded.  Deterministic given the seed and the sequence of calls.
"""

from __future__ import annotations

import numpy as np

from .data.batch import collate, draw_set_sizes, take_photos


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
    ):
        self.faces = faces
        self.k = photos_per_identity
        self.new_per_step = new_per_step
        self.initial = initial
        self.window = difficulty_window
        self.capacity = capacity
        self.collections: list = []  # lap_model.data.synthetic.Collection, oldest first
        self.next_index = first_index

    def _add(self, difficulty: float, rng: np.random.Generator):
        seed = int(rng.integers(0, 2**31))
        self.collections.append(self.faces.render_collection(self.next_index, self.k, difficulty, seed))
        self.next_index += 1
        if len(self.collections) > self.capacity:
            self.collections.pop(0)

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
        chosen = [
            take_photos(self.collections[i], rng.choice(self.k, size=n, replace=False))
            for i, n in zip(picks, sizes, strict=True)
        ]
        return collate(chosen)

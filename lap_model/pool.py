"""A growing pool of synthetic collections, so training is not bound by the generator's speed.

Rendering a collection of six 64 px photos takes about 0.35 s on one core here, while a training
step wants about 28 photos.  The pool renders a few new identities every step (at the current
curriculum difficulty) and draws each batch from identities of nearby difficulty, each with a
random subset of its photos.  Diversity grows with training time while the cost per step stays
bounded.  Deterministic given the seed and the sequence of calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class _Entry:
    difficulty: float
    images: np.ndarray  # (K, S, S, 3) float32 in [0, 1]
    regions: np.ndarray  # (K, S, S) uint8
    canonical_depth: np.ndarray  # (S, S), NaN outside the face


class GrowingPool:
    """``sample_batch`` with the signature the trainer expects from a source."""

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
        self.entries: list[_Entry] = []
        self.next_index = first_index

    def _add(self, difficulty: float, rng: np.random.Generator):
        c = self.faces.render_collection(self.next_index, self.k, difficulty, int(rng.integers(0, 2**31)))
        self.next_index += 1
        self.entries.append(_Entry(difficulty, c.images.astype(np.float32), c.regions, c.canonical_depth))
        if len(self.entries) > self.capacity:
            self.entries.pop(0)

    def _near(self, difficulty: float) -> np.ndarray:
        d = np.array([e.difficulty for e in self.entries])
        idx = np.flatnonzero(np.abs(d - difficulty) <= self.window)
        if len(idx) < 4:  # not enough nearby yet: the closest ones
            idx = np.argsort(np.abs(d - difficulty))[: max(4, len(idx))]
        return idx

    def sample_batch(
        self, batch_identities: int, set_size_range=(1, 6), difficulty: float = 0.0, rng=None
    ) -> dict:
        """photos (B, Nmax, 3, S, S) in [-1, 1], set_mask (B, Nmax), regions (B, Nmax, S, S),
        canonical_depth (B, S, S) with NaN outside the face."""
        rng = rng if rng is not None else np.random.default_rng()
        if not self.entries:
            for _ in range(self.initial):
                self._add(difficulty, rng)
        for _ in range(self.new_per_step):
            self._add(difficulty, rng)
        near = self._near(difficulty)
        picks = rng.choice(near, size=batch_identities, replace=len(near) < batch_identities)
        lo, hi = set_size_range
        sizes = rng.integers(lo, min(hi, self.k) + 1, size=batch_identities)
        nmax = int(sizes.max())
        s = self.entries[0].images.shape[1]
        photos = np.zeros((batch_identities, nmax, s, s, 3), np.float32)
        regions = np.zeros((batch_identities, nmax, s, s), np.uint8)
        mask = np.zeros((batch_identities, nmax), bool)
        canon = np.zeros((batch_identities, s, s), np.float32)
        for b, (e, n) in enumerate(zip((self.entries[i] for i in picks), sizes, strict=True)):
            chosen = rng.choice(self.k, size=n, replace=False)
            photos[b, :n] = e.images[chosen]
            regions[b, :n] = e.regions[chosen]
            mask[b, :n] = True
            canon[b] = e.canonical_depth
            if n < nmax:  # padding repeats the first photo (weight 0, never in a loss)
                photos[b, n:] = e.images[chosen[0]]
        return {
            "photos": torch.from_numpy(photos).permute(0, 1, 4, 2, 3).contiguous() * 2 - 1,
            "set_mask": torch.from_numpy(mask),
            "regions": torch.from_numpy(regions),
            "canonical_depth": torch.from_numpy(canon),
        }

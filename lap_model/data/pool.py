"""A pool of pre-rendered synthetic collections on disk, for training faster than rendering allows.

Rendering on the fly costs ~10 ms a photo plus ~50 ms per new identity on one core (docs/data.md),
which a training step that wants ~100 photos per second cannot afford.  The pool renders
``identities x levels x photos_per_identity`` photos once, deterministically, into ``.npy`` files
under ``cache_dir/<key>/`` (memory-mapped when read, so the pool need not fit in RAM), and then
serves batches in the format of :mod:`lap_model.data.batch` at thousands of photos per second.

``key`` hashes everything the pixels depend on (generator version, seed, image size, supersampling,
pool shape, levels, training or held-out range), so a changed setting never reads a stale pool.
Building is resumable (``done.npy`` marks finished identities) and can be split across processes
with ``build(part=(j, m))``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..errors import LapError
from .batch import as_generator, collate, draw_set_sizes
from .synthetic import Collection

POOL_VERSION = 1  # bump when the generator's pixels change


def _float_to_unit8(x: np.ndarray) -> np.ndarray:
    return np.clip(np.round(x * 255), 0, 255).astype(np.uint8)


class SyntheticPool:
    """Pre-rendered synthetic collections on disk (module docstring).  The trainer does not use it (its
    pool is :class:`lap_model.pool.GrowingPool`, which renders a few identities per step); it serves the
    speed measurement (:mod:`lap_model.data.speed`), the tests and anyone who wants a fixed data set."""

    def __init__(self, faces, cache_dir, identities: int = 500, photos_per_identity: int = 6,
                 levels=(0.0, 0.5, 1.0), heldout: bool = False):  # fmt: skip
        if identities < 1 or photos_per_identity < 1 or not levels:
            raise ValueError("a pool needs at least one identity, one photo and one difficulty level")
        if identities > faces.cfg.num_identities:
            raise ValueError(
                f"the pool asks for {identities} identities, the config allows {faces.cfg.num_identities}"
            )
        self.faces = faces
        self.identities = int(identities)
        self.photos = int(photos_per_identity)
        self.levels = tuple(sorted(float(d) for d in levels))
        self.first_index = faces.cfg.heldout_offset if heldout else 0
        spec = {
            "version": POOL_VERSION,
            "seed": faces.seed,
            "synthetic": dataclasses.asdict(faces.cfg),
            "identities": self.identities,
            "photos": self.photos,
            "levels": self.levels,
            "first_index": self.first_index,
        }
        self.spec = spec
        key = hashlib.sha1(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:12]
        self.dir = Path(cache_dir) / f"pool-{key}"
        self._arrays: dict[str, np.ndarray] | None = None

    # -- files --------------------------------------------------------------------------------

    def _shapes(self) -> dict[str, tuple[tuple[int, ...], str]]:
        s, n_l, n_i, n_p = self.faces.size, len(self.levels), self.identities, self.photos
        per_photo = (n_l, n_i, n_p)
        return {
            "images": (per_photo + (s, s, 3), "uint8"),
            "depth": (per_photo + (s, s), "float16"),
            "normals": (per_photo + (s, s, 3), "int8"),
            "regions": (per_photo + (s, s), "uint8"),
            "flags": (per_photo + (s, s), "uint8"),  # bit 0: face mask, bit 1: occluded
            "poses": (per_photo + (3,), "float32"),
            "translations": (per_photo + (3,), "float32"),
            "ambient": (per_photo, "float32"),
            "diffuse": (per_photo, "float32"),
            "direction": (per_photo + (3,), "float32"),
            "canonical_depth": ((n_i, s, s), "float32"),
            "canonical_albedo": ((n_i, s, s, 3), "uint8"),
            "canonical_mask": ((n_i, s, s), "bool"),
            "done": ((n_i,), "bool"),
        }

    def _create(self) -> None:
        """Create the empty memory-mapped files, atomically (a temp folder renamed into place)."""
        self.dir.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".pool-", dir=self.dir.parent))
        try:
            for name, (shape, dtype) in self._shapes().items():
                np.lib.format.open_memmap(tmp / f"{name}.npy", mode="w+", dtype=dtype, shape=shape).flush()
            (tmp / "manifest.json").write_text(json.dumps(self.spec, indent=1, sort_keys=True))
            os.rename(tmp, self.dir)
        except OSError:
            if not (self.dir / "manifest.json").exists():
                raise
        finally:
            if tmp.exists():
                shutil.rmtree(tmp, ignore_errors=True)

    def _open(self, mode: str) -> dict[str, np.ndarray]:
        arrays = {}
        for name, (shape, _) in self._shapes().items():
            path = self.dir / f"{name}.npy"
            try:
                arrays[name] = np.load(path, mmap_mode=mode)
            except (OSError, ValueError) as exc:
                raise LapError(
                    f"{path}: cannot read the pool file ({exc}); delete {self.dir} to rebuild"
                ) from None
            if arrays[name].shape != shape:
                raise LapError(
                    f"{path}: shape {arrays[name].shape}, expected {shape}; delete {self.dir} to rebuild"
                )
        return arrays

    @property
    def complete(self) -> bool:
        if not (self.dir / "manifest.json").exists():
            return False
        return bool(np.load(self.dir / "done.npy", mmap_mode="r").all())

    # -- building -----------------------------------------------------------------------------

    def build(self, progress=None, part: tuple[int, int] = (0, 1)) -> None:
        """Render every identity not done yet whose position k satisfies k % part[1] == part[0]."""
        if not (self.dir / "manifest.json").exists():
            self._create()
        arrays = self._open("r+")
        todo = [k for k in range(self.identities) if k % part[1] == part[0] and not arrays["done"][k]]
        for step, k in enumerate(todo):
            self._render_identity(arrays, k)
            if progress is not None:
                progress(step + 1, len(todo))
        for a in arrays.values():
            a.flush()
        self._arrays = None

    def _render_identity(self, arrays: dict[str, np.ndarray], k: int) -> None:
        index = self.first_index + k
        identity = self.faces.identity(index)
        arrays["canonical_depth"][k] = identity.canonical_depth
        arrays["canonical_albedo"][k] = _float_to_unit8(identity.canonical_albedo)
        arrays["canonical_mask"][k] = identity.canonical_mask
        for level_index, level in enumerate(self.levels):
            c = self.faces.render_collection(index, self.photos, level, level_index)
            at = (level_index, k)
            arrays["images"][at] = _float_to_unit8(c.images)
            arrays["depth"][at] = c.depth_view.astype(np.float16)
            arrays["normals"][at] = np.round(np.nan_to_num(c.normals) * 127).astype(np.int8)
            arrays["regions"][at] = c.regions
            arrays["flags"][at] = c.mask.astype(np.uint8) | (c.occluded.astype(np.uint8) << 1)
            arrays["poses"][at] = c.poses
            arrays["translations"][at] = c.translations
            arrays["ambient"][at] = c.lights["ambient"]
            arrays["diffuse"][at] = c.lights["diffuse"]
            arrays["direction"][at] = c.lights["direction"]
        arrays["done"][k] = True
        arrays["done"].flush()

    # -- sampling -----------------------------------------------------------------------------

    def _level_for(self, rng: np.random.Generator, difficulty: float) -> int:
        """A level near ``difficulty``: between two levels, the upper with probability by proximity."""
        levels = np.asarray(self.levels)
        d = float(np.clip(difficulty, levels[0], levels[-1]))
        upper = int(np.searchsorted(levels, d))
        if upper == 0 or levels[upper] == d:
            return upper
        lower = upper - 1
        p_upper = (d - levels[lower]) / (levels[upper] - levels[lower])
        return upper if rng.random() < p_upper else lower

    def sample_batch(
        self, batch_identities: int, set_size_range=(1, 6), difficulty: float = 0.0, rng=None
    ) -> dict:
        """A batch (keys of :mod:`lap_model.data.batch`, built by its ``collate``) from the pool; sets
        larger than the pool's ``photos_per_identity`` are cut to it."""
        if self._arrays is None:
            if not self.complete:
                raise LapError(f"{self.dir}: the synthetic pool is not built yet; call build() first")
            self._arrays = self._open("r")
        rng = as_generator(rng)
        sizes = np.minimum(draw_set_sizes(rng, batch_identities, set_size_range), self.photos)
        ks = rng.integers(0, self.identities, batch_identities)
        levels = [self._level_for(rng, difficulty) for _ in range(batch_identities)]
        photo_ids = [np.sort(rng.choice(self.photos, n, replace=False)) for n in sizes]
        return collate([self._collection(*args) for args in zip(ks, levels, photo_ids, strict=True)])

    def _collection(self, k: int, level: int, ids: np.ndarray) -> Collection:
        """The stored photos ``ids`` of pool identity ``k`` at level ``level``, as a Collection.

        The pool stores no expressions: they are NaN."""
        a, at = self._arrays, (level, k, ids)
        flags = a["flags"][at]
        mask = (flags & 1).astype(bool)
        normals = a["normals"][at].astype(np.float32) / 127
        normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-6)
        normals[~mask] = np.nan
        return Collection(
            identity_index=self.first_index + int(k), photo_ids=np.asarray(ids, np.int64),
            difficulty=self.levels[level], images=a["images"][at].astype(np.float32) / 255,
            depth_view=a["depth"][at].astype(np.float32), normals=normals, mask=mask,
            regions=a["regions"][at], occluded=(flags & 2).astype(bool),
            canonical_depth=np.asarray(a["canonical_depth"][k], np.float32),
            canonical_albedo=a["canonical_albedo"][k].astype(np.float32) / 255,
            canonical_mask=np.asarray(a["canonical_mask"][k]),
            poses=a["poses"][at], translations=a["translations"][at],
            lights={name: a[name][at] for name in ("ambient", "diffuse", "direction")},
            expressions=np.full((len(ids), 5), np.nan, np.float32),
        )  # fmt: skip

"""Training batches of photo sets, as torch tensors.

A batch holds ``B`` identities, each with a set of 1..Nmax photos (set sizes vary; ``set_mask``
marks the real photos, the rest is padding).  Keys and shapes (S = image size):

==================  ======================  ===================================================
photos              [B, Nmax, 3, S, S]      float32 in [-1, 1]; padding 0
set_mask            [B, Nmax]               bool, True for a real photo
depth_view          [B, Nmax, S, S]         float32, depth in each photo's view, NaN off the face
normals             [B, Nmax, 3, S, S]      float32, camera-space unit normals, NaN off the face
mask                [B, Nmax, S, S]         bool, the face (occluded parts included)
regions             [B, Nmax, S, S]         uint8: 0 background, 1 skin, 2 eyes, 3 brows, 4 mouth
occluded            [B, Nmax, S, S]         bool, an occluder hides the pixel
canonical_depth     [B, S, S]               float32, frontal neutral depth, NaN off the face
canonical_albedo    [B, 3, S, S]            float32 in [0, 1]
canonical_mask      [B, S, S]               bool
poses               [B, Nmax, 3]            float32 degrees (pitch, yaw, roll); padding 0
translations        [B, Nmax, 3]            float32, model units
light_ambient       [B, Nmax]               float32
light_diffuse       [B, Nmax]               float32
light_direction     [B, Nmax, 3]            float32 unit, from the surface toward the light
identity            [B]                     int64 identity indices
difficulty          [B]                     float32, the difficulty each set was rendered at
==================  ======================  ===================================================
"""

from __future__ import annotations

import numpy as np


def as_generator(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)


def draw_set_sizes(rng: np.random.Generator, count: int, set_size_range) -> np.ndarray:
    lo, hi = int(set_size_range[0]), int(set_size_range[1])
    if lo < 1 or hi < lo:
        raise ValueError(f"set_size_range must be (min >= 1, max >= min), got {set_size_range!r}")
    return rng.integers(lo, hi + 1, count)


def sample_batch(faces, batch_identities: int, set_size_range=(1, 6), difficulty: float = 0.0, rng=None,
                 heldout: bool = False) -> dict:  # fmt: skip
    """Render a batch on the fly from ``faces`` (a :class:`~lap_model.data.synthetic.SyntheticFaces`).

    Identities are drawn uniformly from the training range (or the held-out range), photo ids at
    random; ``rng`` (a Generator, a seed or None) makes the draw reproducible.
    """
    rng = as_generator(rng)
    if batch_identities < 1:
        raise ValueError(f"batch_identities must be >= 1, got {batch_identities}")
    sizes = draw_set_sizes(rng, batch_identities, set_size_range)
    first = faces.cfg.heldout_offset if heldout else 0
    indices = first + rng.integers(0, faces.cfg.num_identities, batch_identities)
    collections = [
        faces.render_collection(int(i), int(n), difficulty, rng) for i, n in zip(indices, sizes, strict=True)
    ]
    return collate(collections)


PER_PHOTO_FIELDS = (
    "photo_ids", "images", "depth_view", "normals", "mask", "regions", "occluded", "poses", "translations",
    "expressions",
)  # fmt: skip


def take_photos(collection, ids):
    """The same :class:`~lap_model.data.synthetic.Collection` with only the photos ``ids`` (in that order)."""
    import dataclasses

    ids = np.asarray(ids)
    fields = {name: getattr(collection, name)[ids] for name in PER_PHOTO_FIELDS}
    lights = {k: v[ids] for k, v in collection.lights.items()}
    return dataclasses.replace(collection, lights=lights, **fields)


def collate(collections) -> dict:
    """Stack :class:`~lap_model.data.synthetic.Collection` objects (any set sizes) into a batch dict."""
    import torch

    b = len(collections)
    nmax = max(len(c) for c in collections)
    s = collections[0].images.shape[1]
    out = {
        "photos": np.zeros((b, nmax, 3, s, s), np.float32),
        "set_mask": np.zeros((b, nmax), bool),
        "depth_view": np.full((b, nmax, s, s), np.nan, np.float32),
        "normals": np.full((b, nmax, 3, s, s), np.nan, np.float32),
        "mask": np.zeros((b, nmax, s, s), bool),
        "regions": np.zeros((b, nmax, s, s), np.uint8),
        "occluded": np.zeros((b, nmax, s, s), bool),
        "canonical_depth": np.stack([c.canonical_depth for c in collections]).astype(np.float32),
        "canonical_albedo": np.stack([c.canonical_albedo.transpose(2, 0, 1) for c in collections]),
        "canonical_mask": np.stack([c.canonical_mask for c in collections]),
        "poses": np.zeros((b, nmax, 3), np.float32),
        "translations": np.zeros((b, nmax, 3), np.float32),
        "light_ambient": np.zeros((b, nmax), np.float32),
        "light_diffuse": np.zeros((b, nmax), np.float32),
        "light_direction": np.zeros((b, nmax, 3), np.float32),
        "identity": np.array([c.identity_index for c in collections], np.int64),
        "difficulty": np.array([c.difficulty for c in collections], np.float32),
    }
    for i, c in enumerate(collections):
        n = len(c)
        out["photos"][i, :n] = c.images.transpose(0, 3, 1, 2) * 2 - 1
        out["set_mask"][i, :n] = True
        out["depth_view"][i, :n] = c.depth_view
        out["normals"][i, :n] = c.normals.transpose(0, 3, 1, 2)
        out["mask"][i, :n] = c.mask
        out["regions"][i, :n] = c.regions
        out["occluded"][i, :n] = c.occluded
        out["poses"][i, :n] = c.poses
        out["translations"][i, :n] = c.translations
        out["light_ambient"][i, :n] = c.lights["ambient"]
        out["light_diffuse"][i, :n] = c.lights["diffuse"]
        out["light_direction"][i, :n] = c.lights["direction"]
    return {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in out.items()}

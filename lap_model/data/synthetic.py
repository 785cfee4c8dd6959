"""Synthetic photo collections with exact ground truth (depth, normals, masks, region labels).

An *identity* is one 3D head (a deformed MediaPipe canonical face mesh, see :mod:`head` and
:mod:`deform`) and one albedo (:mod:`texture`); every photo of it shows that same shape and albedo,
seen under its own pose, light, expression, background, occluders and camera noise.

Determinism: identity ``index`` depends only on (seed, index); photo ``photo_id`` of an identity
depends only on (seed, index, photo_id, difficulty).  Each aspect of a photo (pose, light,
expression, background, occluders, noise) draws from its own generator, and the random numbers are
drawn before ``difficulty`` scales them, so raising the difficulty widens the same photo's pose
and light rather than giving a different photo.

Geometry and framing are documented in docs/data.md; in short: the pinhole camera of
:mod:`lap_model.camera` (fov 10 deg), the face about 1 unit away (nose tip ~0.93, cheeks ~1.02), and in
the canonical view the face oval (MediaPipe landmarks 234 to 454) spans ``camera.FRAMING_OVAL_WIDTH`` of
the image width, centred, with the eyes at ``camera.FRAMING_EYE_HEIGHT`` of the height.  Outside the
face, consumers fill depth maps with ``camera.BORDER_DEPTH`` (1.05, the renderer's border depth).
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..camera import frame_identity, view_transform
from ..config import SyntheticConfig
from ..errors import ConfigError
from .deform import apply_expression, sample_identity_shape
from .head import MATERIAL_SKIN, head_template, template_to_camera
from .photo_params import PhotoParams, sample_photo_params
from .render import Lighting, SurfaceLook, eye_pixels, render_head
from .scene import background, camera_effects, occluders
from .skin_features import hair_coverage
from .texture import REGION_BACKGROUND, Appearance, build_textures
from .topology import ambient_occlusion, vertex_normals

SUPPORTED_SIZES = (64, 128)
TEXTURE_SCALE = 4  # texture side = TEXTURE_SCALE x image size


@dataclass(frozen=True)
class Identity:
    """One synthetic person: a neutral 3D head and its albedo, plus the canonical ground truth."""

    index: int
    positions: np.ndarray  # (G, 3) neutral geometry in template units (cm, y up, z toward the viewer)
    shape_coefficients: np.ndarray  # (K,) of deform.identity_basis()
    scale: float  # template -> canonical camera: p_cam = offset + scale * (x, -y, -z)
    offset: np.ndarray  # (3,)
    look: SurfaceLook  # prefiltered textures (albedo + gloss), region labels, ambient occlusion
    appearance: Appearance
    canonical_depth: np.ndarray  # (S, S) float32, NaN outside the face
    canonical_albedo: np.ndarray  # (S, S, 3) float32, 0 where no head is
    canonical_normals: np.ndarray  # (S, S, 3) float32, NaN outside the face
    canonical_mask: np.ndarray  # (S, S) bool, the face

    @property
    def albedo_textures(self) -> np.ndarray:
        """(3, T, T, 3) skin atlas, eye and mouth albedo."""
        return self.look.textures[..., :3]

    def canonical_vertices(self) -> np.ndarray:
        """(G, 3) the neutral head in the canonical camera frame."""
        return template_to_camera(self.positions, self.scale, self.offset)


@dataclass(frozen=True)
class Photo:
    image: np.ndarray  # (S, S, 3) float32 in [0, 1]
    depth_view: np.ndarray  # (S, S) float32, NaN outside the face
    normals: np.ndarray  # (S, S, 3) float32 unit, camera space, NaN outside the face
    mask: np.ndarray  # (S, S) bool, face surface (occluded or not)
    regions: np.ndarray  # (S, S) uint8, REGION_* as a face parser would see it (occluders -> 0)
    occluded: np.ndarray  # (S, S) bool, an occluder covers the pixel
    params: PhotoParams
    vertices: np.ndarray  # (G, 3) camera-space geometry of this photo (for checks)


@dataclass(frozen=True)
class Collection:
    """N photos of one identity with their ground truth (numpy arrays)."""

    identity_index: int
    photo_ids: np.ndarray  # (N,) int64
    difficulty: float
    images: np.ndarray  # (N, S, S, 3) float32 in [0, 1]
    depth_view: np.ndarray  # (N, S, S) float32, NaN outside the face
    normals: np.ndarray  # (N, S, S, 3) float32, NaN outside the face
    mask: np.ndarray  # (N, S, S) bool
    regions: np.ndarray  # (N, S, S) uint8
    occluded: np.ndarray  # (N, S, S) bool
    canonical_depth: np.ndarray  # (S, S) float32, NaN outside the face
    canonical_albedo: np.ndarray  # (S, S, 3) float32
    canonical_mask: np.ndarray  # (S, S) bool
    poses: np.ndarray  # (N, 3) degrees: pitch, yaw, roll
    translations: np.ndarray  # (N, 3)
    lights: dict[str, np.ndarray]  # ambient (N,), diffuse (N,), direction (N, 3), specular (N,)
    expressions: np.ndarray  # (N, 5): smile, jaw_open, right_eye_close, left_eye_close, brow_raise

    def __len__(self) -> int:
        return len(self.images)


def _grow_hair(positions: np.ndarray, app: Appearance) -> np.ndarray:
    """Push the scalp out where the identity has hair: hair has volume, a painted scalp would not.

    Only the skull rings move (never the face, whose depth is ground truth), fading in from the
    face oval so the hairline has a soft step rather than a cliff.
    """
    t = head_template()
    rings = t.ring_vertices
    normals = vertex_normals(positions)
    fade = np.clip(t.ring_fraction[rings] / 0.2, 0.0, 1.0)
    lift = app.hair_volume * hair_coverage(positions[rings], app) * fade
    out = positions.copy()
    out[rings] += normals[rings] * lift[:, None]
    return out


# ---------------------------------------------------------------------------------------------


class SyntheticFaces:
    """Deterministic synthetic identities and their photo collections.

    ``cfg.image_size`` is 64 (native) or 128.  Training identities are indices in
    ``[0, cfg.num_identities)``; held-out ones start at ``cfg.heldout_offset`` (:meth:`heldout_index`).
    """

    IDENTITY_CACHE = 256  # identities kept in memory (an identity takes ~3 MB at 64 px)

    def __init__(self, cfg: SyntheticConfig = SyntheticConfig(), seed: int = 0):  # noqa: B008 (frozen)
        if cfg.image_size not in SUPPORTED_SIZES:
            raise ConfigError(f"synthetic.image_size must be one of {SUPPORTED_SIZES}, not {cfg.image_size}")
        if cfg.heldout_offset < cfg.num_identities:
            raise ConfigError(
                f"synthetic.heldout_offset ({cfg.heldout_offset}) must be >= num_identities "
                f"({cfg.num_identities}) so held-out identities are never trained on"
            )
        if cfg.supersample < 1 or cfg.supersample > 4:
            raise ConfigError(f"synthetic.supersample must be 1..4, not {cfg.supersample}")
        self.cfg = cfg
        self.seed = int(seed)
        self.size = cfg.image_size
        self.texture_size = 4 * cfg.image_size
        self._identities: OrderedDict[int, Identity] = OrderedDict()

    # -- identities --------------------------------------------------------------------------

    def heldout_index(self, k: int) -> int:
        """Index of the k-th held-out identity (disjoint from every training index)."""
        return self.cfg.heldout_offset + int(k)

    def identity(self, index: int) -> Identity:
        index = _check_index(index)
        if index in self._identities:
            self._identities.move_to_end(index)
            return self._identities[index]
        identity = self._make_identity(index)
        self._identities[index] = identity
        if len(self._identities) > self.IDENTITY_CACHE:
            self._identities.popitem(last=False)
        return identity

    def _make_identity(self, index: int) -> Identity:
        seq = np.random.SeedSequence([self.seed, 0x1D, index])
        shape_seq, texture_seq = seq.spawn(2)
        coeffs, displacement = sample_identity_shape(np.random.default_rng(shape_seq))
        textures = build_textures(
            np.random.default_rng(texture_seq), TEXTURE_SCALE * self.size, self.cfg.supersample
        )
        positions = _grow_hair(head_template().positions + displacement, textures.appearance)
        scale, offset = frame_identity(positions)
        look = SurfaceLook(
            textures=np.concatenate([textures.albedo, textures.gloss[..., None]], axis=-1),
            labels=textures.labels,
            ambient_occlusion=ambient_occlusion(positions),
        )
        empty = np.zeros(0)
        identity = Identity(index, positions, coeffs, scale, offset, look, textures.appearance,
                            empty, empty, empty, empty.astype(bool))  # fmt: skip
        return self._with_canonical(identity)

    def _with_canonical(self, identity: Identity) -> Identity:
        """Frontal, neutral, unlit: the ground truth of the model's canonical depth and albedo."""
        size, n = self.size, self.cfg.supersample
        backdrop = np.zeros((size * n, size * n, 3))
        out = self.render(identity, identity.canonical_vertices(), None, backdrop)
        return dataclasses.replace(
            identity,
            canonical_depth=out.depth,
            canonical_albedo=out.colour,
            canonical_normals=out.normals,
            canonical_mask=out.mask,
        )

    # -- photos ------------------------------------------------------------------------------

    def photo_generators(self, index: int, photo_id: int) -> dict[str, np.random.Generator]:
        seq = np.random.SeedSequence([self.seed, 0xF0, _check_index(index), int(photo_id)])
        names = ("pose", "light", "expression", "background", "occluders", "noise")
        return {name: np.random.default_rng(s) for name, s in zip(names, seq.spawn(len(names)), strict=True)}

    def render_photo(self, index: int, photo_id: int, difficulty: float) -> Photo:
        """Photo ``photo_id`` of identity ``index`` at ``difficulty`` in [0, 1]."""
        d = float(np.clip(difficulty, 0.0, 1.0))
        identity = self.identity(index)
        rng = self.photo_generators(index, photo_id)
        params = self.photo_params(rng, d)
        canonical = template_to_camera(self.posed(identity, params), identity.scale, identity.offset)
        cam = view_transform(canonical, params.rotation_deg, params.translation)
        size, n = self.size, self.cfg.supersample
        out = self.render(identity, cam, params.light, background(rng["background"], size * n))
        skin = (
            identity.appearance.skin
            * params.light.colour
            * (params.light.ambient + 0.5 * params.light.diffuse)
        )
        occ_colour, occ_alpha = occluders(rng["occluders"], size, d, self.eye_pixels(cam), skin)
        image = out.colour * (1 - occ_alpha[..., None]) + occ_colour * occ_alpha[..., None]
        image = camera_effects(np.clip(image, 0, 1).astype(np.float32), rng["noise"], d)
        occluded = occ_alpha > 0.5
        regions = np.where(occluded, REGION_BACKGROUND, out.regions).astype(np.uint8)
        return Photo(image, out.depth, out.normals, out.mask, regions, occluded, params, cam)

    # The generator's mesh: what a generator on another face model (lap_model.data.ict) replaces.

    def photo_params(self, rng: dict[str, np.random.Generator], difficulty: float) -> PhotoParams:
        return sample_photo_params(rng, difficulty)

    def posed(self, identity: Identity, params: PhotoParams) -> np.ndarray:
        """(G, 3) the identity's geometry with the photo's expression, template units."""
        return apply_expression(identity.positions, params.expression)

    def render(self, identity: Identity, vertices_cam: np.ndarray, light: Lighting | None,
               backdrop: np.ndarray):  # fmt: skip
        return render_head(identity.look, vertices_cam, light, backdrop, self.size, self.cfg.supersample)

    def eye_pixels(self, vertices_cam: np.ndarray) -> np.ndarray:
        """(2, 2) the pixels of the eye centres (where glasses go)."""
        return eye_pixels(vertices_cam, self.size)

    def render_collection(self, index: int, n_photos: int, difficulty: float, rng_or_seed=0) -> Collection:
        """``n_photos`` photos of identity ``index``.

        ``rng_or_seed``: an int picks the photo ids deterministically from (seed, index, that int);
        a ``numpy.random.Generator`` draws them from it.
        """
        if n_photos < 1:
            raise ValueError(f"n_photos must be >= 1, got {n_photos}")
        if isinstance(rng_or_seed, np.random.Generator):
            photo_ids = rng_or_seed.integers(0, 2**62, n_photos)
        else:
            seq = np.random.SeedSequence([self.seed, 0xC0, _check_index(index), int(rng_or_seed)])
            photo_ids = np.random.default_rng(seq).integers(0, 2**62, n_photos)
        photos = [self.render_photo(index, int(pid), difficulty) for pid in photo_ids]
        identity = self.identity(index)
        return _stack_collection(identity, photo_ids, difficulty, photos)

    def sample_batch(self, batch_identities: int, set_size_range=(1, 6), difficulty: float = 0.0, rng=None,
                     heldout: bool = False) -> dict:  # fmt: skip
        """A training batch as torch tensors (see :func:`lap_model.data.batch.collate`)."""
        from .batch import sample_batch

        return sample_batch(self, batch_identities, set_size_range, difficulty, rng, heldout)


def _check_index(index) -> int:
    if isinstance(index, (bool, float)) or int(index) != index or int(index) < 0:
        raise ValueError(f"identity and photo indices are non-negative integers, got {index!r}")
    return int(index)


def _stack_collection(identity: Identity, photo_ids, difficulty, photos: list[Photo]) -> Collection:
    params = [p.params for p in photos]
    return Collection(
        identity_index=identity.index,
        photo_ids=np.asarray(photo_ids, np.int64),
        difficulty=float(difficulty),
        images=np.stack([p.image for p in photos]),
        depth_view=np.stack([p.depth_view for p in photos]),
        normals=np.stack([p.normals for p in photos]),
        mask=np.stack([p.mask for p in photos]),
        regions=np.stack([p.regions for p in photos]),
        occluded=np.stack([p.occluded for p in photos]),
        canonical_depth=identity.canonical_depth,
        canonical_albedo=identity.canonical_albedo,
        canonical_mask=identity.canonical_mask,
        poses=np.stack([q.rotation_deg for q in params]).astype(np.float32),
        translations=np.stack([q.translation for q in params]).astype(np.float32),
        lights={
            "ambient": np.array([q.light.ambient for q in params], np.float32),
            "diffuse": np.array([q.light.diffuse for q in params], np.float32),
            "direction": np.stack([q.light.direction for q in params]).astype(np.float32),
            "specular": np.array([q.light.specular for q in params], np.float32),
            "shadow": np.array([q.light.shadow_softness > 0 for q in params]),
        },
        expressions=np.stack([q.expression.as_array() for q in params]).astype(np.float32),
    )


__all__ = ["SyntheticFaces", "Identity", "Collection", "Photo", "PhotoParams", "MATERIAL_SKIN"]

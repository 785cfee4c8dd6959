"""A second face generator: ICT-FaceKit's scan-derived head under the same photos.

The canonical-mesh generator (:mod:`lap_model.data.synthetic`) deforms MediaPipe's 468-vertex mesh
with smooth bumps: its faces are piecewise flat between the landmarks, and a network that learns
a residual on MediaPipe's landmarks learns those shapes.  This one draws people from ICT-FaceKit's
100 identity modes (principal components of light-stage scans; MIT licence, the template vendored in
``lap_model/head/assets``), with its 53 expression shapes, its eyeballs, teeth, gums and tongue, and
renders them in the same camera, framing, lighting, backgrounds, occluders and camera noise.

* **Shape:** the neutral head plus ``N(0, 1)`` coefficients (clipped at 2.5) on the 100 modes, in
  MediaPipe's template units (a fixed similarity puts ICT's mean face onto MediaPipe's canonical
  mesh through the 468 landmark correspondences of the vendored template).
* **Appearance:** the canonical generator's procedural skin, brows, lips, beard and hair atlas,
  transferred onto ICT's UV atlas through a landmark-driven warp (each ICT point is moved by the
  interpolated offsets of the 468 landmarks onto the canonical template, where the atlas is defined),
  so brows sit on ICT's brow ridge and lips on its lips; hair stands off the scalp as a cap; the eyes
  get a sclera, an iris of the identity's colour and a pupil, the mouth teeth and gums.
* **Expression:** each photo's expression (smile or frown, jaw, blinks, brows; :mod:`synthetic`)
  drives the matching ICT shapes, plus up to two further shapes (pucker, funnel, puff, sneer,
  squint, jaw or mouth sideways, ...) of size up to 0.6 x difficulty.
* **Ground truth:** "face" is the region of ICT's skin that the canonical template's face covers
  (fixed on the topology), its eye sockets, eyeballs and mouth: as for the canonical generator.

Identity ``index`` depends only on (seed, index), with another stream than the canonical
generator's; held-out identities start at ``cfg.heldout_offset``, as there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..camera import frame_identity
from ..head.template import load_template
from .ict_look import ict_look
from .ict_topology import ict_basis, ict_topology, landmarks, warp_to_canonical
from .render import eye_pixels, render_head
from .skin_features import hair_coverage
from .synthetic import (
    TEXTURE_SCALE,
    Identity,
    PhotoParams,
    SyntheticFaces,
    sample_photo_params,
)
from .topology import vertex_normals

IDENTITY_CLIP = 2.5
HAIR_FADE = 1.5  # cm from the face region over which the hair cap rises to its full height
EXTRA_SHAPES = (
    ("mouthPucker",), ("mouthFunnel",), ("cheekPuff_L", "cheekPuff_R"), ("noseSneer_L", "noseSneer_R"),
    ("eyeSquint_L", "eyeSquint_R"), ("eyeWide_L", "eyeWide_R"), ("mouthLeft",), ("mouthRight",),
    ("jawLeft",), ("jawRight",), ("mouthRollLower",), ("mouthShrugUpper",),
    ("mouthPress_L", "mouthPress_R"), ("mouthDimple_L", "mouthDimple_R"),
    ("mouthStretch_L", "mouthStretch_R"), ("cheekSquint_L", "cheekSquint_R"),
    ("mouthUpperUp_L", "mouthUpperUp_R"), ("mouthLowerDown_L", "mouthLowerDown_R"), ("jawForward",),
)  # fmt: skip


# ---------------------------------------------------------------------------------------------
# Shape and expression


def sample_ict_shape(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(coefficients (100,), neutral positions (V, 3)) of one ICT identity, template units."""
    basis = ict_basis()
    coeffs = np.clip(rng.standard_normal(len(basis.identity)), -IDENTITY_CLIP, IDENTITY_CLIP)
    positions = basis.neutral + np.tensordot(coeffs.astype(np.float32), basis.identity, axes=1)
    return coeffs, positions


def grow_hair_cap(positions: np.ndarray, appearance) -> np.ndarray:
    """Raise the scalp where the identity has hair (outside the face region only), fading in from it."""
    topo = ict_topology()
    face_vertices = np.unique(topo.geometry_triangles[topo.is_face])
    scalp = np.setdiff1d(np.flatnonzero(load_template().part_mask(("head_neck",))), face_vertices)
    warped = warp_to_canonical(positions[scalp], landmarks(positions))
    dist, _ = cKDTree(positions[face_vertices]).query(positions[scalp])
    lift = appearance.hair_volume * hair_coverage(warped, appearance) * np.clip(dist / HAIR_FADE, 0, 1)
    out = positions.copy()
    out[scalp] += vertex_normals(positions, topo)[scalp] * lift[:, None]
    return out


@dataclass(frozen=True)
class IctPhotoParams(PhotoParams):
    shape_weights: np.ndarray = None  # (53,) ICT expression weights of the photo


def expression_weights(params: PhotoParams, extra_u: np.ndarray, difficulty: float) -> np.ndarray:
    """(53,) ICT weights: the photo's expression on the matching shapes, then up to two extra shapes."""
    names = ict_basis().names
    w = np.zeros(len(names))
    e = params.expression

    def put(shape_names, value):
        for n in shape_names:
            w[names.index(n)] = max(w[names.index(n)], value)

    put(("mouthSmile_L", "mouthSmile_R"), max(e.smile, 0.0))
    put(("mouthFrown_L", "mouthFrown_R"), max(-e.smile, 0.0) * 2)
    put(("jawOpen",), e.jaw_open)
    put(("eyeBlink_R",), e.right_eye_close)
    put(("eyeBlink_L",), e.left_eye_close)
    put(("browInnerUp_L", "browInnerUp_R", "browOuterUp_L", "browOuterUp_R"), max(e.brow_raise, 0.0))
    put(("browDown_L", "browDown_R"), max(-e.brow_raise, 0.0) * 2)
    for k in range(2):
        if extra_u[3 * k] < difficulty:
            pick = EXTRA_SHAPES[int(extra_u[3 * k + 1] * len(EXTRA_SHAPES)) % len(EXTRA_SHAPES)]
            put(pick, 0.6 * difficulty * extra_u[3 * k + 2])
    return np.clip(w, 0.0, 1.0)


# ---------------------------------------------------------------------------------------------


class IctFaces(SyntheticFaces):
    """Deterministic ICT-FaceKit identities and their photo collections (same interface as
    :class:`~lap_model.data.synthetic.SyntheticFaces`: ``identity``, ``render_photo``,
    ``render_collection``, ``sample_batch``, ``heldout_index``)."""

    IDENTITY_CACHE = 64  # an ICT identity holds ~3 MB of textures plus its 24k-vertex geometry

    def _make_identity(self, index: int) -> Identity:
        seq = np.random.SeedSequence([self.seed, 0x1C7, index])
        shape_seq, texture_seq = seq.spawn(2)
        coeffs, positions = sample_ict_shape(np.random.default_rng(shape_seq))
        size = TEXTURE_SCALE * self.size
        look, appearance = ict_look(positions, np.random.default_rng(texture_seq), size, self.cfg.supersample)
        positions = grow_hair_cap(positions, appearance)
        scale, offset = frame_identity(landmarks(positions))
        empty = np.zeros(0)
        identity = Identity(index, positions, coeffs, scale, offset, look, appearance,
                            empty, empty, empty, empty.astype(bool))  # fmt: skip
        return self._with_canonical(identity)

    def photo_params(self, rng, difficulty: float) -> PhotoParams:
        base = sample_photo_params(rng, difficulty)
        extra = rng["expression"].uniform(0, 1, 6)  # drawn after the canonical generator's draws
        weights = expression_weights(base, extra, difficulty)
        return IctPhotoParams(base.rotation_deg, base.translation, base.light, base.expression, weights)

    def posed(self, identity: Identity, params: PhotoParams) -> np.ndarray:
        weights = getattr(params, "shape_weights", None)
        if weights is None or not np.any(weights):
            return identity.positions
        delta = np.tensordot(weights.astype(np.float32), ict_basis().expression, axes=1)
        return identity.positions + delta

    def render(self, identity, vertices_cam, light, backdrop):
        return render_head(identity.look, vertices_cam, light, backdrop, self.size, self.cfg.supersample,
                           ict_topology())  # fmt: skip

    def eye_pixels(self, vertices_cam: np.ndarray) -> np.ndarray:
        return eye_pixels(landmarks(vertices_cam), self.size)


class MixedFaces:
    """Two generators behind one interface: identity ``index`` comes from the ICT generator when a
    fixed hash of the index falls below ``ict_fraction``, else from the canonical-mesh one.

    Each index has one generator for good, so a pool's identities keep their photos consistent."""

    def __init__(self, canonical: SyntheticFaces, ict: IctFaces, ict_fraction: float):
        self.canonical, self.ict, self.ict_fraction = canonical, ict, float(ict_fraction)
        self.cfg, self.size, self.seed = canonical.cfg, canonical.size, canonical.seed

    def source(self, index: int) -> SyntheticFaces:
        u = ((int(index) * 2654435761) % 2**32) / 2**32  # Knuth's multiplicative hash
        return self.ict if u < self.ict_fraction else self.canonical

    def heldout_index(self, k: int) -> int:
        return self.canonical.heldout_index(k)

    def identity(self, index: int) -> Identity:
        return self.source(index).identity(index)

    def render_photo(self, index: int, photo_id: int, difficulty: float):
        return self.source(index).render_photo(index, photo_id, difficulty)

    def render_collection(self, index: int, n_photos: int, difficulty: float, rng_or_seed=0):
        return self.source(index).render_collection(index, n_photos, difficulty, rng_or_seed)


def make_faces(cfg, seed: int = 0):
    """The generator ``cfg.generator`` names (a SyntheticConfig): "canonical", "ict" or "mixed"."""
    from ..errors import ConfigError

    if cfg.generator == "canonical":
        return SyntheticFaces(cfg, seed)
    if cfg.generator == "ict":
        return IctFaces(cfg, seed)
    if cfg.generator == "mixed":
        return MixedFaces(SyntheticFaces(cfg, seed), IctFaces(cfg, seed), cfg.ict_fraction)
    raise ConfigError(f"synthetic.generator must be 'canonical', 'ict' or 'mixed', not {cfg.generator!r}")

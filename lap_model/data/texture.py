"""Procedural albedo for a synthetic identity: skin, lips, brows, eyes, mouth, hair.

Three textures per identity, one per material of :mod:`head` (same size T x T, stacked):

* skin atlas: the cylindrical map of the whole head.  Each texel knows the template-space point it
  covers (:func:`atlas_positions`), so regions such as the hairline or a beard are defined in 3D
  ("above y = 8 cm at the front") rather than by hand in texture space.
* eye: sclera, iris and pupil; u across the eye opening, v from the upper to the lower lid.
* mouth: the cavity and teeth seen when the jaw opens; v = 0 at the upper lip, 1 at the lower.
  (These two are drawn in :mod:`eye_mouth`; the noise they all use is :mod:`noise`.)

Each texture comes with a region-label texture (``REGION_*``) and a gloss texture (how much
specular light a texel reflects).  Colours are display values in [0, 1], as the image is formed
(albedo x shading, no gamma), matching the model's image formation.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

from .. import face_mesh as lm
from ..raster import interpolate, rasterize
from .appearance import Appearance
from .eye_mouth import eye_texture, mouth_texture
from .head import MATERIAL_EYE, MATERIAL_MOUTH, MATERIAL_SKIN, NUM_MATERIALS, head_template
from .noise import fractal_noise, smoothstep, value_noise
from .skin_features import (
    brow_density,
    eye_bottom,
    eyelash_lines,
    gauss_at,
    hair_mask,
    polygon_mask,
    with_beard,
    with_freckles,
    with_moles,
)

REGION_BACKGROUND, REGION_SKIN, REGION_EYES, REGION_BROWS, REGION_MOUTH = 0, 1, 2, 3, 4

SKIN_TONES = np.array(
    [
        [0.94, 0.80, 0.71],
        [0.87, 0.68, 0.56],
        [0.76, 0.56, 0.42],
        [0.62, 0.43, 0.30],
        [0.45, 0.30, 0.21],
        [0.30, 0.19, 0.13],
    ]
)
HAIR_COLOURS = np.array(
    [
        [0.06, 0.05, 0.05],  # black
        [0.16, 0.10, 0.07],  # dark brown
        [0.30, 0.19, 0.12],  # brown
        [0.48, 0.34, 0.20],  # light brown
        [0.72, 0.58, 0.37],  # blond
        [0.46, 0.21, 0.10],  # auburn
        [0.52, 0.51, 0.50],  # grey
        [0.78, 0.77, 0.75],  # white
    ]
)
HAIR_WEIGHTS = np.array([0.3, 0.22, 0.16, 0.1, 0.08, 0.05, 0.06, 0.03])
IRIS_COLOURS = np.array(
    [
        [0.18, 0.11, 0.07],
        [0.33, 0.19, 0.10],
        [0.40, 0.31, 0.16],
        [0.30, 0.40, 0.26],
        [0.33, 0.46, 0.60],
        [0.45, 0.49, 0.52],
    ]
)
IRIS_WEIGHTS = np.array([0.4, 0.25, 0.1, 0.08, 0.12, 0.05])
SMALL_TEXTURE = 32  # eye and mouth textures are drawn at this size (they cover a few pixels)
# Prefilter blur (sigma_x, sigma_y) per material, as a fraction of the texture side (see _prefilter).
TEXTURE_BLUR = {MATERIAL_SKIN: (0.0035, 0.0035), MATERIAL_EYE: (0.045, 0.16), MATERIAL_MOUTH: (0.03, 0.1)}


@dataclass(frozen=True)
class Textures:
    albedo: np.ndarray  # (NUM_MATERIALS, T, T, 3) float32
    labels: np.ndarray  # (NUM_MATERIALS, T, T) uint8, REGION_*
    gloss: np.ndarray  # (NUM_MATERIALS, T, T) float32 in [0, 1]
    appearance: Appearance


# ---------------------------------------------------------------------------------------------
# Where every skin texel lies on the template head


@dataclass(frozen=True)
class AtlasGeometry:
    positions: np.ndarray  # (T, T, 3) template point of each texel (nearest covered texel if none)
    on_face: np.ndarray  # (T, T) bool, the texel belongs to the face proper (MediaPipe's mesh)
    on_neck: np.ndarray  # (T, T) bool
    landmark_uv: np.ndarray  # (468, 2) texel coordinates (x, y) of the face vertices


@cache
def atlas_geometry(size: int) -> AtlasGeometry:
    t = head_template()
    skin = np.flatnonzero(t.material == MATERIAL_SKIN)
    tris = t.triangles[skin]
    uv_px = t.uv * (size - 1)
    # Triangles across the seam at the back of the head would smear over the whole atlas.
    span = np.ptp(t.uv[tris][:, :, 0], axis=1)
    tris, skin = tris[span < 0.5], skin[span < 0.5]
    fragments = rasterize(uv_px, np.ones(len(uv_px)), tris, size, perspective=False, cull=0)
    positions = interpolate(fragments, tris, t.positions[t.render_source])
    covered = fragments.covered
    positions = _fill_from_nearest(positions, covered)
    tri_face = np.zeros(len(tris), bool)
    tri_face[:] = t.is_face[skin]
    on_face = covered & tri_face[np.maximum(fragments.triangle, 0)]
    neck_set = np.zeros(t.num_geometry, bool)
    neck_set[t.neck_vertices] = True
    on_neck = covered & neck_set[t.render_source[tris[np.maximum(fragments.triangle, 0), 0]]]
    return AtlasGeometry(positions.astype(np.float32), on_face, on_neck, uv_px[: lm.NUM_VERTICES])


def _fill_from_nearest(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Give uncovered texels the value of the nearest covered one (bilinear lookups at edges stay sane)."""
    _, labels = cv2.distanceTransformWithLabels(
        (~valid).astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
    )
    ys, xs = np.nonzero(valid)
    lookup = np.zeros(labels.max() + 1, np.int64)
    lookup[labels[valid]] = np.arange(len(ys))
    nearest = lookup[labels]
    return values[ys[nearest], xs[nearest]]


# ---------------------------------------------------------------------------------------------
# Appearance


def sample_appearance(rng: np.random.Generator) -> Appearance:
    tone = rng.uniform(0, len(SKIN_TONES) - 1)
    lo = int(np.floor(tone))
    hi = min(lo + 1, len(SKIN_TONES) - 1)
    skin = SKIN_TONES[lo] + (tone - lo) * (SKIN_TONES[hi] - SKIN_TONES[lo])
    undertone = rng.uniform(-1, 1) * 0.04
    skin = np.clip(skin * np.array([1 + undertone, 1.0, 1 - undertone]) * rng.uniform(0.95, 1.05), 0, 1)
    darkness = tone / (len(SKIN_TONES) - 1)
    hair_weights = HAIR_WEIGHTS.copy()
    hair_weights[:2] *= 1 + 4 * darkness  # darker skin, darker hair, more often
    hair = HAIR_COLOURS[rng.choice(len(HAIR_COLOURS), p=hair_weights / hair_weights.sum())]
    hair = np.clip(hair * rng.uniform(0.85, 1.15), 0, 1)
    brow = np.clip(np.minimum(hair * 0.8, skin * 0.45) + 0.02, 0, 1)
    iris_weights = IRIS_WEIGHTS.copy()
    iris_weights[:2] *= 1 + 6 * darkness
    iris = IRIS_COLOURS[rng.choice(len(IRIS_COLOURS), p=iris_weights / iris_weights.sum())]
    lip = skin * np.array([0.86, 0.58, 0.58]) + np.array([0.05, 0.0, 0.01])
    if rng.random() < 0.1:  # lipstick
        lip = np.array([rng.uniform(0.5, 0.75), rng.uniform(0.08, 0.25), rng.uniform(0.12, 0.3)])
    long_hair = rng.random() < 0.35
    return Appearance(
        skin=skin.astype(np.float32),
        hair=hair.astype(np.float32),
        brow=brow.astype(np.float32),
        iris=iris.astype(np.float32),
        lip=np.clip(lip, 0, 1).astype(np.float32),
        hairline_y=rng.uniform(4.6, 6.0) if rng.random() < 0.15 else rng.uniform(6.8, 9.8),
        bald=(not long_hair) and rng.random() < 0.07,
        long_hair=long_hair,
        beard=0.0 if long_hair or rng.random() > 0.3 else rng.uniform(0.25, 1.0),
        freckles=rng.random() < 0.15,
        hair_volume=rng.uniform(1.0, 2.2) if long_hair else rng.uniform(0.2, 1.0),
    )


def build_textures(rng: np.random.Generator, size: int, subsamples: int = 1) -> Textures:
    """The textures of one identity, prefiltered for ``subsamples`` samples per pixel (see
    :func:`_prefilter`)."""
    app = sample_appearance(rng)
    albedo = np.zeros((NUM_MATERIALS, size, size, 3), np.float32)
    labels = np.zeros((NUM_MATERIALS, size, size), np.uint8)
    gloss = np.zeros((NUM_MATERIALS, size, size), np.float32)
    skin, labels[MATERIAL_SKIN], skin_gloss = _skin_atlas(app, rng, size)
    albedo[MATERIAL_SKIN] = _prefilter(skin, MATERIAL_SKIN, size, subsamples)
    gloss[MATERIAL_SKIN] = skin_gloss
    for material, make in ((MATERIAL_EYE, eye_texture), (MATERIAL_MOUTH, mouth_texture)):
        tex, material_gloss = make(app, rng, SMALL_TEXTURE)
        albedo[material] = _prefilter(tex, material, size, subsamples)
        gloss[material] = material_gloss[0, 0]
    labels[MATERIAL_EYE] = REGION_EYES
    labels[MATERIAL_MOUTH] = REGION_MOUTH
    return Textures(np.clip(albedo, 0, 1), labels, gloss, app)


def _prefilter(texture: np.ndarray, material: int, size: int, subsamples: int) -> np.ndarray:
    """Blur a texture to the detail one output sample can show, and bring it to ``size``.

    A texel grid much finer than the pixels aliases into speckle.  The blur is about
    0.4 x (texels per output sample): the skin atlas has ~2 texels per pixel, while an eye, only
    ~8 x 2 pixels at 64 px, spans its whole texture (eye and mouth are made small, blurred there
    and enlarged: the same result as blurring at full size, at a fraction of the cost).
    """
    side = texture.shape[0]
    sx, sy = (s * side / subsamples for s in TEXTURE_BLUR[material])
    out = cv2.GaussianBlur(texture.astype(np.float32), (0, 0), sigmaX=max(sx, 0.1), sigmaY=max(sy, 0.1))
    if side != size:
        out = cv2.resize(out, (size, size), interpolation=cv2.INTER_LINEAR)
    return out


# ---------------------------------------------------------------------------------------------
# The skin atlas


def _skin_tone(app: Appearance, rng: np.random.Generator, geo: AtlasGeometry, texel: float):
    """Skin: tone, blotches, pores, redness on cheeks and nose, shading-free darker neck, freckles and
    moles.  Returns (skin (T, T, 3), pores (T, T)), the pores for the lips' grain."""
    size, lmuv = geo.positions.shape[0], geo.landmark_uv
    blotch = fractal_noise(rng, size, 6, 3)
    pores = value_noise(rng, size, size // 3)
    skin = app.skin[None, None, :] * (1 + 0.07 * blotch[..., None] + 0.012 * pores[..., None])
    redness = rng.uniform(0.3, 1.0)
    red = sum(gauss_at(size, lmuv[i], 9 * texel) for i in (50, 280)) * 0.8 + gauss_at(
        size, lmuv[4], 4 * texel
    )
    skin += (redness * red)[..., None] * np.array([0.05, -0.02, -0.015], np.float32)
    skin *= (
        1
        - 0.06 * sum(gauss_at(size, eye_bottom(lmuv, e), 3.5 * texel) for e in (lm.RIGHT_EYE, lm.LEFT_EYE))
    )[..., None]
    skin[geo.on_neck] *= 0.9
    if app.freckles:
        skin = with_freckles(skin, rng, lmuv, size, app)
    return with_moles(skin, rng, lmuv, size), pores


def _skin_atlas(app: Appearance, rng: np.random.Generator, size: int):
    geo = atlas_geometry(size)
    p = geo.positions
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    lmuv = geo.landmark_uv
    texel = size / 256.0  # feature sizes below are in texels of a 256 atlas

    skin, pores = _skin_tone(app, rng, geo, texel)
    labels = np.where(geo.on_face, REGION_SKIN, REGION_BACKGROUND).astype(np.uint8)
    gloss = (
        0.25
        + 0.3 * ((y > 3.0) & (np.abs(x) < 4.0) & (z > 0))
        + 0.3 * ((np.abs(x) < 1.6) & (y > -2) & (y < 3))
    )

    if app.beard > 0:
        skin = with_beard(skin, rng, p, app, size, ~geo.on_neck)
    lips = polygon_mask(size, lmuv[list(lm.LIPS_OUTER)], blur=0.8 * texel)
    skin = skin * (1 - lips[..., None]) + lips[..., None] * (app.lip * (1 + 0.04 * pores[..., None]))
    labels[lips > 0.5] = REGION_MOUTH
    gloss = gloss + 0.25 * lips

    lashes = eyelash_lines(size, lmuv, texel)
    skin *= (1 - 0.75 * lashes)[..., None]
    brows, brow_label = brow_density(size, lmuv, rng, texel)
    skin = skin * (1 - brows[..., None]) + brows[..., None] * app.brow
    labels[brow_label & geo.on_face] = REGION_BROWS

    hair = hair_mask(p, app, rng, size)
    strands = fractal_noise(rng, size, 3, 3, aspect=10.0)
    hair_colour = (
        app.hair * (1 + 0.3 * strands[..., None]) * (0.85 + 0.15 * smoothstep((y + 10) / 20))[..., None]
    )
    skin = skin * (1 - hair[..., None]) + hair[..., None] * hair_colour
    labels[(hair > 0.5) & geo.on_face] = REGION_BACKGROUND
    gloss = gloss * (1 - hair) + 0.15 * hair
    return np.clip(skin, 0, 1), labels, np.clip(gloss, 0, 1).astype(np.float32)



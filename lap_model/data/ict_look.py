"""The ICT generator's appearance: the canonical generator's procedural atlas moved onto ICT's UVs.

Each texel of ICT's skin atlas knows its point on the head; the landmark warp of :mod:`ict` moves
that point onto MediaPipe's template, where :mod:`texture` paints skin, brows, lips, beard and hair,
and the texel takes the colour, gloss and region label found there.  The eyeballs get a polar map
(pupil, iris of the identity's colour, limbus, sclera), the inside of the mouth three colours.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..raster import interpolate, rasterize
from .ict_topology import (
    MATERIAL_EYEBALL,
    MATERIAL_INSIDE,
    chart_uv,
    ict_neighbours,
    ict_topology,
    landmarks,
    warp_to_canonical,
)
from .noise import fractal_noise
from .render import SurfaceLook
from .texture import REGION_EYES, REGION_MOUTH, build_textures
from .topology import Topology, ambient_occlusion


def ict_look(positions: np.ndarray, rng: np.random.Generator, size: int, supersample: int):
    """(SurfaceLook, Appearance) of an ICT head: the canonical atlas transferred onto ICT's UVs."""
    tex = build_textures(rng, size, supersample)
    topo = ict_topology()
    warped = warp_to_canonical(positions, landmarks(positions))
    textures = np.zeros((3, size, size, 4), np.float32)
    labels = np.zeros((3, size, size), np.uint8)
    skin = topo.material == 0
    uv_chart = _skin_texel_charts(topo, warped, skin, size)
    canonical = np.concatenate([tex.albedo[0], tex.gloss[0][..., None]], axis=-1)
    textures[0] = _bilinear(canonical, uv_chart)
    labels[0] = _nearest(tex.labels[0], uv_chart)
    textures[MATERIAL_EYEBALL] = _eyeball_texture(tex.appearance.iris, rng, size)
    labels[MATERIAL_EYEBALL] = REGION_EYES
    textures[MATERIAL_INSIDE] = _mouth_texture(size)
    labels[MATERIAL_INSIDE] = REGION_MOUTH
    look = SurfaceLook(textures, labels, ambient_occlusion(positions, topo, ict_neighbours()))
    return look, tex.appearance


def _skin_texel_charts(topo: Topology, warped: np.ndarray, skin: np.ndarray, size: int) -> np.ndarray:
    """(T, T, 2) the canonical-atlas coordinates of every texel of ICT's skin atlas."""
    tris = topo.triangles[skin]
    frags = rasterize(topo.uv * (size - 1), np.ones(len(topo.uv)), tris, size, perspective=False, cull=0)
    points = interpolate(frags, tris, warped[topo.render_source])
    covered = frags.covered
    flat = points.reshape(-1, 3)
    uv = np.zeros((size * size, 2))
    uv[covered.reshape(-1)] = chart_uv(flat[covered.reshape(-1)])
    return _fill_uncovered(uv.reshape(size, size, 2), covered)


def _fill_uncovered(values: np.ndarray, covered: np.ndarray) -> np.ndarray:
    """Texels outside every polygon take the nearest covered texel's value (bilinear lookups at seams)."""
    _, labels = cv2.distanceTransformWithLabels(
        (~covered).astype(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
    )
    ys, xs = np.nonzero(covered)
    lookup = np.zeros((labels.max() + 1, values.shape[-1]))
    lookup[labels[ys, xs]] = values[ys, xs]
    return np.where(covered[..., None], values, lookup[labels])


def _bilinear(texture: np.ndarray, uv: np.ndarray) -> np.ndarray:
    size = texture.shape[0]
    mx = (uv[..., 0] * (size - 1)).astype(np.float32)
    my = (uv[..., 1] * (size - 1)).astype(np.float32)
    return cv2.remap(texture.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _nearest(labels: np.ndarray, uv: np.ndarray) -> np.ndarray:
    size = labels.shape[0]
    x = np.clip(np.round(uv[..., 0] * (size - 1)).astype(np.int64), 0, size - 1)
    y = np.clip(np.round(uv[..., 1] * (size - 1)).astype(np.int64), 0, size - 1)
    return labels[y, x]


def _eyeball_texture(iris: np.ndarray, rng: np.random.Generator, size: int) -> np.ndarray:
    """(T, T, 4) the polar eyeball map of :func:`_corner_uvs`: pupil, iris, limbus, sclera; wet gloss."""
    ys, xs = np.mgrid[0:size, 0:size] / (size - 1)
    angle = np.hypot(xs - 0.5, ys - 0.5) * 180.0  # degrees from the eye's axis
    streaks = 0.85 + 0.3 * fractal_noise(rng, size, 3, 4)
    sclera = np.array([0.86, 0.82, 0.78]) * (1 - 0.25 * np.clip((angle - 40) / 50, 0, 1))[..., None]
    sclera = sclera * np.array([1.0, 0.93, 0.9]) ** np.clip((angle - 45) / 45, 0, 1)[..., None]
    colour = np.where((angle < 28.0)[..., None], iris * streaks[..., None], sclera)
    colour = np.where(((angle > 25.0) & (angle < 28.0))[..., None], colour * 0.6, colour)
    colour = np.where((angle < 9.0)[..., None], 0.03, colour)
    return np.concatenate([colour, np.full((size, size, 1), 0.8)], axis=-1).astype(np.float32)


def _mouth_texture(size: int) -> np.ndarray:
    """(T, T, 4) three colours along u: teeth, gums and tongue, the mouth's lining."""
    out = np.zeros((size, size, 4), np.float32)
    third = size // 3
    out[:, :third] = (0.82, 0.78, 0.68, 0.5)
    out[:, third : 2 * third] = (0.62, 0.26, 0.26, 0.3)
    out[:, 2 * third :] = (0.35, 0.12, 0.12, 0.1)
    return out

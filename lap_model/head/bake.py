"""The photo texture re-targeted to the head's UV atlas.

The face relief's texture (:mod:`lap_model.phototexture`: projected, de-lit, visibility-weighted,
blended and completed by symmetry) lies in the canonical frame. Each texel of the head's skin atlas
(face and head-and-neck parts) is a point on the fitted head (its UV triangle, barycentric weights);
posed in the photo's expression and projected into the canonical frame it reads the face texture, where
that point is the surface LAP saw (its depth agrees with LAP's depth, it faces the camera, it lies in
the face mask). The weight fades over the mask's rim; everything else gets the face's skin tone (its
median), the mouth socket a darker shade of it, and the scalp a neutral colour (:func:`scalp_weights`:
hair is not modelled, and a bald skin tone there reads as a bald head). The atlas is H x 2H (face tile
left, back of the head right), H = ``size``.

The texel -> (triangle, barycentric) map depends on the template alone: it is made once per size.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

from .. import camera
from .deform import sample_image
from .template import SKIN_PARTS, load_template

MOUTH_SHADE = np.array([0.55, 0.3, 0.3])  # the mouth socket: the skin tone darkened towards red
GRAZING = (0.25, 0.55)  # the photo's weight fades in between these cosines of the view angle
DEPTH_TOLERANCE = 0.012  # model units (about 1 cm): a texel point within this of LAP's depth is seen
# The scalp: above a hairline that runs (template cm, y up, z forward) from 4.5 cm over the brows at the
# front (z >= 8) down over the ears' tops (z = 0) to the nape (z <= -6), feathered over 1.5 cm
HAIRLINE = ((-6.0, -3.0), (0.0, 5.0), (8.0, 10.5))  # (z, y) knots, linear between them
HAIRLINE_FEATHER = 1.5
SCALP_SHADE = 0.4  # the scalp's neutral grey, as a share of the skin tone's mean (a dark neutral)


@dataclass(frozen=True)
class TexelMap:
    rows: np.ndarray  # (N,) texel rows (row 0 at the top of the image)
    cols: np.ndarray  # (N,)
    corners: np.ndarray  # (N, 3) the template corners of the triangle the texel lies in
    bary: np.ndarray  # (N, 3) float32
    part: np.ndarray  # (N,) the template part index
    shape: tuple[int, int]


def _raster_group(px: np.ndarray, window: int, start: np.ndarray):
    """Texels (tri, row, col, bary) of triangles ``px`` (G, 3, 2) inside ``window``-sized boxes."""
    dy, dx = np.mgrid[0:window, 0:window]
    cols = start[:, None, None, 0] + dx[None]
    rows = start[:, None, None, 1] + dy[None]
    a, b, c = (px[:, k, None, None, :] for k in range(3))
    v0, v1 = b - a, c - a
    den = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
    qx, qy = cols - a[..., 0], rows - a[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        w1 = (qx * v1[..., 1] - qy * v1[..., 0]) / den
        w2 = (v0[..., 0] * qy - v0[..., 1] * qx) / den
    w0 = 1.0 - w1 - w2
    inside = (w0 >= -1e-6) & (w1 >= -1e-6) & (w2 >= -1e-6) & (den != 0)
    tri = np.broadcast_to(np.arange(len(px))[:, None, None], inside.shape)[inside]
    return tri, rows[inside], cols[inside], np.stack([w0[inside], w1[inside], w2[inside]], 1)


def uv_texels(uv: np.ndarray, height: int, width: int):
    """(triangle, row, col, barycentric (N, 3)) of every texel centre of a (height, width) image that
    triangles with corner UVs ``uv`` (T, 3, 2) cover, the first triangle winning where they overlap."""
    px = np.stack([uv[..., 0] * width - 0.5, (1.0 - uv[..., 1]) * height - 0.5], -1)
    lo, hi = np.floor(px.min(1)).astype(int), np.ceil(px.max(1)).astype(int)
    windows = 2 ** np.ceil(np.log2(np.maximum((hi - lo).max(1) + 1, 1))).astype(int)
    found = [[], [], [], []]
    for window in np.unique(windows):
        group = np.flatnonzero(windows == window)
        for chunk in np.array_split(group, max(1, len(group) * window * window // 2_000_000)):
            tri, r, c, bary = _raster_group(px[chunk], int(window), lo[chunk])
            for store, value in zip(found, (chunk[tri], r, c, bary), strict=True):
                store.append(value)
    tri, rows, cols, bary = (np.concatenate(x) for x in found)
    ok = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    tri, rows, cols, bary = tri[ok], rows[ok], cols[ok], bary[ok]
    _, first = np.unique(rows * width + cols, return_index=True)
    return tri[first], rows[first], cols[first], bary[first].astype(np.float32)


@cache
def texel_map(size: int) -> TexelMap:
    """Which skin triangle every texel centre of the (size, 2 size) atlas lies in (first one wins)."""
    template = load_template()
    corners = template.triangle_corners(SKIN_PARTS)
    tri, rows, cols, bary = uv_texels(template.corner_uvs[corners].astype(np.float64), size, 2 * size)
    part = template.face_part[np.searchsorted(template.face_starts, corners[tri, 0], side="right") - 1]
    return TexelMap(rows, cols, corners[tri], bary, part, (size, 2 * size))


@dataclass(frozen=True)
class FaceTexels:
    """The texels a photo can reach (the face and the head-and-neck skin: the forehead's top, the
    temples and the ears lie on the head part), ready for one sparse product per bake."""

    flat: np.ndarray  # (N,) flat texel index into the (H * W) atlas
    interpolate: object  # scipy.sparse (N, V): the barycentric weights of each texel's triangle
    mouth: np.ndarray  # flat texel indices of the mouth socket
    shape: tuple[int, int]


@cache
def face_texels(size: int) -> FaceTexels:
    from scipy import sparse

    template, tm = load_template(), texel_map(size)
    skin = tm.part <= 1  # the face and head_neck parts (SKIN_PARTS' first two)
    verts = template.corner_verts[tm.corners[skin]]
    rows = np.repeat(np.arange(len(verts)), 3)
    matrix = sparse.csr_matrix((tm.bary[skin].ravel(), (rows, verts.ravel())),
                               shape=(len(verts), template.num_vertices), dtype=np.float32)  # fmt: skip
    flat = tm.rows * tm.shape[1] + tm.cols
    return FaceTexels(flat[skin], matrix, flat[tm.part == 2], tm.shape)


@cache
def texel_points(size: int) -> np.ndarray:
    """(N, 3) float32: the point of the template's neutral head (cm) at each texel of :func:`texel_map`."""
    template, tm = load_template(), texel_map(size)
    corners = np.asarray(template.neutral, np.float32)[template.corner_verts[tm.corners]]
    return np.einsum("nk,nkd->nd", tm.bary, corners)


@cache
def scalp_weights(size: int) -> np.ndarray:
    """(size * 2 size,) flat atlas weights in [0, 1]: how far each skin texel lies in the scalp, above
    ``HAIRLINE`` on the template's neutral head (0 for texels no skin triangle covers)."""
    tm, points = texel_map(size), texel_points(size)
    knots_z, knots_y = (np.array(k, np.float32) for k in zip(*HAIRLINE, strict=True))
    above = points[:, 1] - np.interp(points[:, 2], knots_z, knots_y)
    t = np.clip(above / HAIRLINE_FEATHER + 0.5, 0.0, 1.0)
    out = np.zeros(tm.shape[0] * tm.shape[1], np.float32)
    out[tm.rows * tm.shape[1] + tm.cols] = np.where(tm.part <= 1, t * t * (3 - 2 * t), 0.0)
    return out


def sample(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``image`` at pixel coordinates (x, y), bilinear, edges replicated."""
    return sample_image(image, x, y, cv2.BORDER_REPLICATE)


def vertex_lookup(posed_camera, normals_camera, depth, weight, fov_deg, tolerance: float = DEPTH_TOLERANCE):
    """Per vertex: its canonical pixel (u, v) and how much the photo texture holds it (seen: within
    ``tolerance`` of LAP's depth; facing; inside ``weight``, the feathered face mask)."""
    res = len(depth)
    f, c = camera.focal_length(res, fov_deg), (res - 1) / 2
    point = posed_camera
    u, v = f * point[:, 0] / point[:, 2] + c, f * point[:, 1] / point[:, 2] + c
    seen = np.abs(sample(depth, u, v) - point[:, 2]) < tolerance
    facing = -(normals_camera * point).sum(1) / np.linalg.norm(point, axis=1)  # cos of the view angle
    grazing = np.clip((facing - GRAZING[0]) / (GRAZING[1] - GRAZING[0]), 0.0, 1.0)  # photos smear there
    return u, v, np.where(seen, grazing * sample(weight, u, v), 0.0)


def bake_size(size: int, texture_side: int) -> int:
    """The atlas height :func:`bake_texture` bakes at before resizing to ``size``."""
    return min(size, max(64, texture_side))


def bake_texture(
    posed_camera: np.ndarray, normals_camera: np.ndarray, texture: np.ndarray,
    depth: np.ndarray, weight: np.ndarray, fov_deg: float, size: int = 1024,
) -> np.ndarray:  # fmt: skip
    """(size, 2 size, 3) the skin atlas.  ``posed_camera`` / ``normals_camera`` (V, 3): the head in the
    photo's expression in the canonical camera (model units); ``texture`` (T, T, 3) the face texture
    of the canonical frame; ``depth`` (R, R) LAP's depth (NaN-free); ``weight`` (R, R) in [0, 1], the
    face mask feathered over its rim.

    The lookup (pixel, weight) is computed per vertex and interpolated across each triangle: the
    triangles span a few texture pixels, so the perspective's curvature inside one is negligible.
    The atlas is baked at most at the face texture's own size (its face tile then holds about as
    many texels as the texture has pixels on the face) and resized up to ``size``: more texels would
    only interpolate the same pixels, at four times the cost."""
    baked = bake_size(size, len(texture))
    if baked < size:
        small = bake_texture(posed_camera, normals_camera, texture, depth, weight, fov_deg, baked)
        return cv2.resize(small, (2 * size, size), interpolation=cv2.INTER_LINEAR)
    texels = face_texels(size)
    u, v, w = vertex_lookup(posed_camera, normals_camera, depth, weight, fov_deg)
    at = texels.interpolate @ np.stack([u, v, w], 1).astype(np.float32)  # (N, 3): u, v, weight per texel
    k = len(texture) / len(depth)  # canonical pixel u -> texel (u + 0.5) k - 0.5
    reached = at[:, 2] > 0  # the back of the head and the neck's sides: no photo reaches them
    at, flat = at[reached], texels.flat[reached]
    colour = sample(texture, (at[:, 0] + 0.5) * k - 0.5, (at[:, 1] + 0.5) * k - 0.5)
    wt = at[:, 2:3]
    sure = colour[::16][wt[::16, 0] > 0.9]  # every 16th texel: plenty for a median, 16 times cheaper
    tone = (np.median(sure, axis=0) if len(sure) > 50 else np.array([0.7, 0.55, 0.45])).astype(np.float32)
    scalp = scalp_weights(size)[:, None]
    out = (1.0 - scalp) * tone + scalp * np.float32(SCALP_SHADE * tone.mean())  # unseen: skin or scalp
    out[texels.mouth] = tone * MOUTH_SHADE.astype(np.float32)
    out[flat] = np.clip(wt * colour + (1.0 - wt) * out[flat], 0.0, 1.0)
    return out.reshape(texels.shape + (3,))

"""The photo texture re-targeted to the head's UV atlas.

The face relief's texture (:mod:`lap_model.phototexture`: projected, de-lit, visibility-weighted,
blended and completed by symmetry) lies in the canonical frame.  Each texel of the head's skin atlas
is a point on the fitted head (the UV triangle it falls in, its barycentric weights); posed in the
photo's expression and projected into the canonical frame it reads the face texture, where that
point is the surface LAP saw (its depth agrees with LAP's depth, it faces the camera, it lies in the
face mask).  The weight fades over the mask's rim; everything else gets the face's skin tone (its
median), the mouth socket a darker shade of it.  The atlas is H x 2H (face tile left, back of the
head right), H = ``size``.

The texel -> (triangle, barycentric) map depends on the template alone: it is made once per size.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

from .. import camera
from .deform import sample_image
from .template import MATERIALS, SKIN_PARTS, load_template

MOUTH_SHADE = np.array([0.55, 0.3, 0.3])  # the mouth socket: the skin tone darkened towards red
GRAZING = (0.25, 0.55)  # the photo's weight fades in between these cosines of the view angle
# the face mask's feather for the texture, pixels: the photo texture holds the face to the mask's edge
# (a 5 % feather, the depth constraint's, painted the skin tone over the face's outline in the front view)
TEXTURE_RIM_PX = 1.5
DEPTH_TOLERANCE = 0.012  # model units (about 1 cm): a texel point within this of LAP's depth is seen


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


@cache
def texel_map(size: int) -> TexelMap:
    """Which skin triangle every texel centre of the (size, 2 size) atlas lies in (first one wins)."""
    template = load_template()
    corners = template.triangle_corners(SKIN_PARTS)
    height, width = size, 2 * size
    uv = template.corner_uvs[corners].astype(np.float64)  # (T, 3, 2)
    px = np.stack([uv[..., 0] * width - 0.5, (1.0 - uv[..., 1]) * height - 0.5], -1)
    lo, hi = np.floor(px.min(1)).astype(int), np.ceil(px.max(1)).astype(int)
    extent = (hi - lo).max(1) + 1
    found = [[], [], [], []]
    for window in np.unique(2 ** np.ceil(np.log2(np.maximum(extent, 1))).astype(int)):
        group = np.flatnonzero(2 ** np.ceil(np.log2(np.maximum(extent, 1))).astype(int) == window)
        for chunk in np.array_split(group, max(1, len(group) * window * window // 2_000_000)):
            tri, r, c, bary = _raster_group(px[chunk], int(window), lo[chunk])
            for store, value in zip(found, (chunk[tri], r, c, bary), strict=True):
                store.append(value)
    tri, rows, cols, bary = (np.concatenate(x) for x in found)
    ok = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
    tri, rows, cols, bary = tri[ok], rows[ok], cols[ok], bary[ok]
    _, first = np.unique(rows * width + cols, return_index=True)
    tri, rows, cols, bary = tri[first], rows[first], cols[first], bary[first]
    part = template.face_part[np.searchsorted(template.face_starts, corners[tri, 0], side="right") - 1]
    return TexelMap(rows, cols, corners[tri], bary.astype(np.float32), part, (height, width))


@dataclass(frozen=True)
class FaceTexels:
    """The face part's texels, ready for one sparse product per bake."""

    flat: np.ndarray  # (N,) flat texel index into the (H * W) atlas
    interpolate: object  # scipy.sparse (N, V): the barycentric weights of each texel's triangle
    mouth: np.ndarray  # flat texel indices of the mouth socket
    shape: tuple[int, int]


@cache
def face_texels(size: int) -> FaceTexels:
    from scipy import sparse

    template, tm = load_template(), texel_map(size)
    face = tm.part == 0
    verts = template.corner_verts[tm.corners[face]]
    rows = np.repeat(np.arange(len(verts)), 3)
    matrix = sparse.csr_matrix((tm.bary[face].ravel(), (rows, verts.ravel())),
                               shape=(len(verts), template.num_vertices), dtype=np.float32)  # fmt: skip
    flat = tm.rows * tm.shape[1] + tm.cols
    return FaceTexels(flat[face], matrix, flat[tm.part == 2], tm.shape)


def _sample(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return sample_image(image, x, y, cv2.BORDER_REPLICATE)


def _vertex_lookup(posed_camera, normals_camera, depth, weight, fov_deg):
    """Per vertex: its canonical pixel (u, v) and how much the photo texture holds it (seen, facing,
    inside the feathered face mask)."""
    res = len(depth)
    f, c = camera.focal_length(res, fov_deg), (res - 1) / 2
    point = posed_camera
    u, v = f * point[:, 0] / point[:, 2] + c, f * point[:, 1] / point[:, 2] + c
    seen = np.abs(_sample(depth, u, v) - point[:, 2]) < DEPTH_TOLERANCE
    facing = -(normals_camera * point).sum(1) / np.linalg.norm(point, axis=1)  # cos of the view angle
    grazing = np.clip((facing - GRAZING[0]) / (GRAZING[1] - GRAZING[0]), 0.0, 1.0)  # photos smear there
    return u, v, np.where(seen, grazing * _sample(weight, u, v), 0.0)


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
    u, v, w = _vertex_lookup(posed_camera, normals_camera, depth, weight, fov_deg)
    at = texels.interpolate @ np.stack([u, v, w], 1).astype(np.float32)  # (N, 3): u, v, weight per texel
    k = len(texture) / len(depth)  # canonical pixel u -> texel (u + 0.5) k - 0.5
    colour = _sample(texture, (at[:, 0] + 0.5) * k - 0.5, (at[:, 1] + 0.5) * k - 0.5)
    wt = at[:, 2:3]
    sure = colour[::16][wt[::16, 0] > 0.9]  # every 16th texel: plenty for a median, 16 times cheaper
    tone = np.median(sure, axis=0) if len(sure) > 50 else np.array([0.7, 0.55, 0.45])
    out = np.empty((texels.shape[0] * texels.shape[1], 3), np.float32)
    out[:] = tone
    out[texels.mouth] = tone * MOUTH_SHADE
    out[texels.flat] = np.clip(wt * colour + (1.0 - wt) * tone, 0.0, 1.0)
    return out.reshape(texels.shape + (3,))


# display (sRGB) values of the materials that take no part of the atlas, where no photo shows them
DEFAULT_COLOURS = {"sclera": (0.85, 0.82, 0.78), "iris": (0.3, 0.2, 0.1), "pupil": (0.01, 0.01, 0.01),
                   "teeth": (0.80, 0.76, 0.66), "gums": (0.55, 0.22, 0.22)}  # fmt: skip
SEEN_TOLERANCE = 0.003  # model units (about 2.5 mm): an eyeball or tooth point this close to LAP's depth
MIN_SEEN = 8  # points the photo must show of a material before it gives the colour
BRIGHT_PERCENTILE = 80.0


def material_colours(posed_camera: np.ndarray, texture: np.ndarray, depth: np.ndarray,
                     fov_deg: float) -> dict[str, tuple[float, float, float]]:  # fmt: skip
    """The colour of each material besides the skin: the sclera's and the teeth's the face texture's
    median over their points that LAP's depth shows (the eye between the lids, the teeth between the
    lips), the iris's at the projected iris centres (:func:`iris_colour`); the rest, and a material
    the photo does not show, :data:`DEFAULT_COLOURS`."""
    template = load_template()
    res = len(depth)
    f, c = camera.focal_length(res, fov_deg), (res - 1) / 2
    k = len(texture) / res
    out = dict(DEFAULT_COLOURS)
    for material in ("sclera", "teeth"):
        mine = np.repeat(template.material_slots == MATERIALS.index(material), template.face_sizes)
        verts = np.unique(template.corner_verts[mine])
        p = posed_camera[verts]
        u, v = f * p[:, 0] / p[:, 2] + c, f * p[:, 1] / p[:, 2] + c
        seen = np.abs(_sample(depth, u, v) - p[:, 2]) < SEEN_TOLERANCE
        if seen.sum() >= MIN_SEEN:
            colour = _sample(texture, (u[seen] + 0.5) * k - 0.5, (v[seen] + 0.5) * k - 0.5)
            out[material] = tuple(float(x) for x in bright_median(colour))
    out["iris"] = tuple(float(x) for x in iris_colour(posed_camera, texture, res, fov_deg))
    return out


def bright_median(colours: np.ndarray) -> np.ndarray:
    """(3,) the median of the brightest fifth of ``colours`` (N, 3): the points of the eye next to the lids
    and of the teeth next to the lips read the lids', the lashes' and the lips' darker pixels."""
    luma = colours @ np.array([0.299, 0.587, 0.114])
    return np.median(colours[luma >= np.percentile(luma, BRIGHT_PERCENTILE)], 0)


def iris_colour(posed_camera: np.ndarray, texture: np.ndarray, res: int, fov_deg: float) -> np.ndarray:
    """(3,) the iris colour: the face texture at the projected centres of both irises (median)."""
    template = load_template()
    f, c = camera.focal_length(res, fov_deg), (res - 1) / 2
    k, out = len(texture) / res, []
    for part in ("iris_l", "iris_r"):
        centre = posed_camera[template.part_mask((part,))].mean(0)
        u, v = f * centre[0] / centre[2] + c, f * centre[1] / centre[2] + c
        x, y = int(round((u + 0.5) * k - 0.5)), int(round((v + 0.5) * k - 0.5))
        r = max(1, round(len(texture) / 128))
        patch = texture[max(0, y - r) : y + r + 1, max(0, x - r) : x + r + 1].reshape(-1, 3)
        if len(patch):
            out.append(np.median(patch, 0))
    return np.median(out, 0) if out else np.array([0.3, 0.2, 0.1])

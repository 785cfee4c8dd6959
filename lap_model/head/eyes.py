"""The head's eyes and teeth from the photo: the eye texture and the plain materials' colours.

The eye texture (E x 2E, the left eye's polar map on the left half, the right's on the right,
:attr:`lap_model.head.template.Template.eye_vertex_uvs`) holds, on each eyeball, the face texture
where the photo shows the eye (a point within 2.5 mm of LAP's depth, facing the camera: between
the lids), and elsewhere a plain eye drawn by the angle from the eye's axis: pupil, iris, sclera in
the colours of :func:`material_colours`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from .. import camera
from .bake import sample, uv_texels, vertex_lookup
from .template import EYE_PARTS, IRIS_HALF_ANGLE, MATERIALS, PUPIL_HALF_ANGLE, load_template

# display (sRGB) values of the materials that take no part of the atlas, where no photo shows them
DEFAULT_COLOURS = {"sclera": (0.85, 0.82, 0.78), "iris": (0.3, 0.2, 0.1), "pupil": (0.01, 0.01, 0.01),
                   "teeth": (0.80, 0.76, 0.66), "gums": (0.55, 0.22, 0.22)}  # fmt: skip
SEEN_TOLERANCE = 0.003  # model units (about 2.5 mm): an eyeball or tooth point this close to LAP's depth
MIN_SEEN = 8  # points the photo must show of a material before it gives the colour
BRIGHT_PERCENTILE = 80.0
EYE_TEXTURE_SIZE = 128  # the eye texture's height (its width is twice that)


@dataclass(frozen=True)
class EyeTexels:
    """The eye texture's texels that an eyeball covers, ready for one sparse product per bake."""

    flat: np.ndarray  # (N,) flat texel index into the (E * 2E) texture
    interpolate: object  # scipy.sparse (N, V): the barycentric weights of each texel's triangle
    angle: np.ndarray  # (N,) degrees from the eye's axis (0: the pupil's centre)
    shape: tuple[int, int]


@cache
def eye_texels(size: int) -> EyeTexels:
    from scipy import sparse

    template = load_template()
    corners = template.triangle_corners(EYE_PARTS)
    uv = template.head_corner_uvs[corners].astype(np.float64)
    tri, rows, cols, bary = uv_texels(uv, size, 2 * size)
    verts = template.corner_verts[corners[tri]]
    matrix = sparse.csr_matrix((bary.ravel(), (np.repeat(np.arange(len(tri)), 3), verts.ravel())),
                               shape=(len(tri), template.num_vertices), dtype=np.float32)  # fmt: skip
    u = (cols + 0.5) / size % 1.0  # each eye's half as a unit square
    v = (rows + 0.5) / size
    angle = np.hypot(u - 0.5, v - 0.5) / 0.5 * 90.0  # the polar map's radius, inverted
    return EyeTexels(rows * 2 * size + cols, matrix, angle, (size, 2 * size))


def eyeball_normals(posed: np.ndarray) -> np.ndarray:
    """(V, 3) unit directions from each eye's centre to its eyeball vertices (zero elsewhere)."""
    template, out = load_template(), np.zeros_like(posed)
    for side in ("l", "r"):
        eye = template.part_mask((f"sclera_{side}", f"iris_{side}"))
        d = posed[eye] - posed[eye].mean(0)
        out[eye] = d / np.linalg.norm(d, axis=1, keepdims=True)
    return out


def bake_eyes(posed_camera: np.ndarray, texture: np.ndarray, depth: np.ndarray, fov_deg: float,
              colours: dict, size: int = EYE_TEXTURE_SIZE) -> np.ndarray:  # fmt: skip
    """(size, 2 size, 3) the eye texture of the head ``posed_camera`` (V, 3; the photo's expression,
    canonical camera) from the face texture (T, T, 3) and LAP's depth (R, R); ``colours`` the plain
    eye's (:func:`material_colours`)."""
    texels = eye_texels(size)
    weight = np.ones_like(depth)
    u, v, w = vertex_lookup(posed_camera, eyeball_normals(posed_camera), depth, weight, fov_deg,
                            tolerance=SEEN_TOLERANCE)  # fmt: skip
    at = texels.interpolate @ np.stack([u, v, w], 1).astype(np.float32)
    k = len(texture) / len(depth)
    photo = sample(texture, (at[:, 0] + 0.5) * k - 0.5, (at[:, 1] + 0.5) * k - 0.5)
    plain = np.array([colours["sclera"], colours["iris"], colours["pupil"]], np.float32)
    angle = texels.angle
    drawn = plain[np.where(angle < PUPIL_HALF_ANGLE, 2, np.where(angle < IRIS_HALF_ANGLE, 1, 0))]
    out = np.empty((texels.shape[0] * texels.shape[1], 3), np.float32)
    out[:] = plain[0]
    out[texels.flat] = at[:, 2:3] * photo + (1.0 - at[:, 2:3]) * drawn
    return np.clip(out, 0.0, 1.0).reshape(texels.shape + (3,))


def material_colours(posed_camera: np.ndarray, texture: np.ndarray, depth: np.ndarray,
                     fov_deg: float) -> dict[str, tuple[float, float, float]]:  # fmt: skip
    """The colour of each material besides the skin: the sclera's and the teeth's the face texture's
    :func:`bright_median` over their points that LAP's depth shows (the eye between the lids, the teeth
    between the lips), the iris's at the projected iris centres (:func:`iris_colour`); the rest, and a
    material the photo does not show, :data:`DEFAULT_COLOURS`."""
    template = load_template()
    res = len(depth)
    k = len(texture) / res
    out = dict(DEFAULT_COLOURS)
    for material in ("sclera", "teeth"):
        mine = np.repeat(template.material_slots == MATERIALS.index(material), template.face_sizes)
        p = posed_camera[np.unique(template.corner_verts[mine])]
        u, v = camera.project(p, res, fov_deg).T
        seen = np.abs(sample(depth, u, v) - p[:, 2]) < SEEN_TOLERANCE
        if seen.sum() >= MIN_SEEN:
            colour = sample(texture, (u[seen] + 0.5) * k - 0.5, (v[seen] + 0.5) * k - 0.5)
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
    k, out = len(texture) / res, []
    for part in ("iris_l", "iris_r"):
        u, v = camera.project(posed_camera[template.part_mask((part,))].mean(0), res, fov_deg)
        x, y = int(round((u + 0.5) * k - 0.5)), int(round((v + 0.5) * k - 0.5))
        r = max(1, round(len(texture) / 128))
        patch = texture[max(0, y - r) : y + r + 1, max(0, x - r) : x + r + 1].reshape(-1, 3)
        if len(patch):
            out.append(np.median(patch, 0))
    return np.median(out, 0) if out else np.array([0.3, 0.2, 0.1])

"""The ICT-FaceKit head in MediaPipe's template units, and what stays fixed on its topology.

The identity and expression shapes moved into the canonical generator's frame, the 468 landmarks on
its skin, the landmark warp onto MediaPipe's template (where the canonical atlas is painted), and the
render topology with its materials and the fixed face region.  Used by :mod:`ict` (shapes and photos)
and :mod:`ict_look` (appearance).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.spatial import cKDTree

from .. import face_mesh as lm
from ..head.correspondence import apply_similarity, similarity
from ..head.template import eye_centre_axis, eye_polar_uvs, load_template
from .head import head_template, load_canonical_mesh
from .head_charts import HEAD_CHART_V, head_chart_uv, neck_chart_uv
from .texture import atlas_geometry
from .topology import Topology

WARP_SIGMA = 1.5  # cm: how far a landmark's offset reaches in the appearance warp
MATERIAL_EYEBALL, MATERIAL_INSIDE = 1, 2
FACE_PARTS_ALWAYS = ("eye_socket_l", "eye_socket_r", "sclera_l", "iris_l", "sclera_r", "iris_r",
                     "mouth_socket", "gums_tongue", "teeth")  # fmt: skip


@dataclass(frozen=True)
class IctBasis:
    neutral: np.ndarray  # (V, 3) template units
    identity: np.ndarray  # (100, V, 3) float32 deltas, template units
    expression: np.ndarray  # (53, V, 3) float32 deltas, template units
    names: tuple[str, ...]


@cache
def ict_basis() -> IctBasis:
    """ICT's shapes, moved by the similarity that puts its mean face's landmarks onto MediaPipe's mesh."""
    t = load_template()
    canonical = load_canonical_mesh()["vertices"].astype(np.float64)
    scale, rot, shift = similarity(landmarks(t.neutral), canonical)
    linear = (scale * rot).T.astype(np.float32)
    return IctBasis(
        neutral=apply_similarity(t.neutral, scale, rot, shift),
        identity=t.identity @ linear,
        expression=t.expression @ linear,
        names=t.expression_names,
    )


def landmarks(vertices: np.ndarray) -> np.ndarray:
    """(468, 3) MediaPipe's landmarks on an ICT head (barycentric points of its skin)."""
    t = load_template()
    corners = vertices[t.mediapipe_triangles]
    return np.einsum("lk,lkc->lc", t.mediapipe_barycentric, corners)


def warp_to_canonical(points: np.ndarray, marks: np.ndarray) -> np.ndarray:
    """Move ICT points onto MediaPipe's template by the landmarks' offsets (Gaussian-weighted).

    Far from every landmark (the back of the head) the weights vanish and points keep their place.
    """
    target = head_template().positions[: lm.NUM_VERTICES]
    offsets = target - marks
    tree = cKDTree(marks)
    dist, idx = tree.query(points, k=16)
    w = np.exp(-(dist**2) / (2 * WARP_SIGMA**2))
    shift = np.einsum("pk,pkc->pc", w, offsets[idx]) / (w.sum(axis=1, keepdims=True) + 0.05)
    return points + shift


def chart_uv(points: np.ndarray) -> np.ndarray:
    """Canonical-atlas coordinates of template-space points: the neck chart for points nearest the
    template's neck, the head chart elsewhere."""
    t = head_template()
    _, nearest = cKDTree(t.positions).query(points)
    on_neck = np.isin(nearest, t.neck_vertices)
    uv = head_chart_uv(points)
    uv[on_neck] = neck_chart_uv(points[on_neck])
    uv[:, 1] = np.where(on_neck, uv[:, 1], np.minimum(uv[:, 1], HEAD_CHART_V))
    return uv


@cache
def ict_topology() -> Topology:
    """ICT's polygons fanned into triangles over render vertices = polygon corners.

    Materials: 0 the skin (ICT's own UV atlas), 1 the eyeballs (a polar map about each eye's axis),
    2 the inside of the mouth.  The face is fixed on the topology: the skin polygons whose centre the
    warp of the mean face puts on the canonical template's face, plus eye sockets, eyes and mouth.
    """
    t = load_template()
    basis = ict_basis()
    corners = t.triangle_corners()
    poly_of_corner = np.repeat(np.arange(len(t.face_sizes)), t.face_sizes)
    tri_part = t.face_part[poly_of_corner[corners[:, 0]]]
    names = np.array(t.part_names)[tri_part]
    material = np.zeros(len(corners), np.int64)
    material[np.isin(names, ("sclera_l", "iris_l", "sclera_r", "iris_r"))] = MATERIAL_EYEBALL
    material[np.isin(names, ("mouth_socket", "gums_tongue", "teeth"))] = MATERIAL_INSIDE
    uv = _corner_uvs(t, basis.neutral, poly_of_corner)
    centre = basis.neutral[t.corner_verts[corners]].mean(axis=1)
    warped = warp_to_canonical(centre, landmarks(basis.neutral))
    on_face = _on_canonical_face(chart_uv(warped))
    is_face = np.where(np.isin(names, FACE_PARTS_ALWAYS), True, on_face & (material == 0))
    tris = _front_facing_winding(corners, t.corner_verts, basis.neutral)
    return Topology(tris, t.corner_verts, uv, material, is_face, t.corner_verts[tris])


def _corner_uvs(t, neutral: np.ndarray, poly_of_corner: np.ndarray) -> np.ndarray:
    uv = t.corner_uvs.astype(np.float64).copy()
    part = np.array(t.part_names)[t.face_part[poly_of_corner]]
    for side in ("l", "r"):
        eye = np.isin(part, (f"sclera_{side}", f"iris_{side}"))
        centre, axis = eye_centre_axis(neutral, t.vertex_part, t.part_names, side)
        uv[eye] = eye_polar_uvs(neutral[t.corner_verts[eye]], centre, axis)
    for name, u in (("teeth", 0.2), ("gums_tongue", 0.5), ("mouth_socket", 0.8)):
        uv[part == name] = (u, 0.5)
    return uv


def _on_canonical_face(uv: np.ndarray) -> np.ndarray:
    """Whether canonical-atlas coordinates lie on the template's face, its eye and mouth openings
    included (they are fills of their own materials there, skin on ICT's eyelids and lips)."""
    from scipy.ndimage import binary_fill_holes

    face = binary_fill_holes(atlas_geometry(256).on_face)
    x = np.clip(np.round(uv[:, 0] * 255).astype(np.int64), 0, 255)
    y = np.clip(np.round(uv[:, 1] * 255).astype(np.int64), 0, 255)
    return face[y, x]


def _front_facing_winding(corners: np.ndarray, corner_verts: np.ndarray, neutral: np.ndarray) -> np.ndarray:
    """Flip the triangles if ICT's winding is the other way round from the renderer's (+1 cull in the
    camera frame): the nose tip's triangles must face the camera in the frontal view."""
    p = neutral[corner_verts[corners]] * np.array([1.0, -1.0, -1.0])  # template -> camera axes
    u, v = p[..., 0] / (1 + p[..., 2] * 0.01), p[..., 1] / (1 + p[..., 2] * 0.01)
    area = (u[:, 1] - u[:, 0]) * (v[:, 2] - v[:, 0]) - (v[:, 1] - v[:, 0]) * (u[:, 2] - u[:, 0])
    nose = np.argsort(-neutral[corner_verts[corners[:, 0]], 2])[:50]  # the triangles nearest the camera
    return corners if np.median(np.sign(area[nose])) > 0 else corners[:, ::-1].copy()


@cache
def ict_neighbours(k: int = 48) -> np.ndarray:
    """(V, k) nearest vertices of each ICT vertex (for the ambient-occlusion estimate)."""
    neutral = ict_basis().neutral
    return cKDTree(neutral).query(neutral, k=k + 1)[1][:, 1:]

"""The mesh a synthetic generator renders: its :class:`Topology` (the canonical-mesh template's by
default, :func:`head_topology`), area-weighted vertex normals and a cheap ambient-occlusion estimate.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from .head import MATERIAL_EYE, head_template

AO_RADIUS = 1.2  # cm, neighbourhood of the concavity estimate
AO_GAIN = 1.1
AO_NEIGHBOURS = 48


@dataclass(frozen=True)
class Topology:
    """The mesh a generator renders: which vertices, triangles, materials and texture coordinates.

    Geometry vertices carry the shape; render vertices are geometry vertices with a texture
    coordinate (``render_source`` maps back), so a seam can have two.  Triangles are wound so that a
    front-facing one has ``cross(p1 - p0, p2 - p0) > 0`` in image coordinates (v down).
    """

    triangles: np.ndarray  # (T, 3) render vertex indices
    render_source: np.ndarray  # (R,) geometry vertex of each render vertex
    uv: np.ndarray  # (R, 2) texture coordinates in the triangle's material, (0, 0) = top-left texel
    material: np.ndarray  # (T,) index into the look's textures
    is_face: np.ndarray  # (T,) True where the ground truth is face
    normal_triangles: np.ndarray  # (N, 3) geometry triangles that define the shading normals

    @property
    def geometry_triangles(self) -> np.ndarray:
        return self.render_source[self.triangles]


@cache
def head_topology() -> Topology:
    """The canonical-mesh template's topology; its normals skip the eye fills (flat lids)."""
    t = head_template()
    normal_triangles = t.geometry_triangles[t.material != MATERIAL_EYE]
    return Topology(t.triangles, t.render_source, t.uv, t.material, t.is_face, normal_triangles)


def vertex_normals(positions: np.ndarray, topology: Topology | None = None) -> np.ndarray:
    """Area-weighted unit vertex normals of the head, pointing out of it.

    The windings are chosen for the image (v down), so in a right-handed frame the outward normal
    is ``-cross(p1 - p0, p2 - p0)``, in the template frame and the camera frame alike.
    """
    tris = (topology or head_topology()).normal_triangles
    p0, p1, p2 = positions[tris[:, 0]], positions[tris[:, 1]], positions[tris[:, 2]]
    face_normals = -np.cross(p1 - p0, p2 - p0)
    out = np.zeros_like(positions)
    for corner in range(3):
        for axis in range(3):
            out[:, axis] += np.bincount(tris[:, corner], face_normals[:, axis], minlength=len(positions))
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)


@cache
def _ao_neighbours() -> np.ndarray:
    """(G, AO_NEIGHBOURS) nearest template vertices of each vertex (identities deform only mildly)."""
    p = head_template().positions
    dist = np.linalg.norm(p[:, None] - p[None], axis=-1)
    return np.argsort(dist, axis=1)[:, 1 : AO_NEIGHBOURS + 1]


def ambient_occlusion(positions: np.ndarray, topology: Topology | None = None,
                      neighbours: np.ndarray | None = None) -> np.ndarray:  # fmt: skip
    """A cheap ambient-occlusion estimate: how far the neighbourhood rises in front of each vertex.

    Vertices in a hollow (eye sockets, beside the nose, mouth corners) see their neighbours stand in
    front of them along the normal; they get darker.  Template units.  ``neighbours`` (G, K): each
    vertex's nearest vertices (default: the canonical template's).
    """
    normals = vertex_normals(positions, topology)
    nbr = _ao_neighbours() if neighbours is None else neighbours
    diff = positions[nbr] - positions[:, None, :]  # (G, K, 3)
    weight = np.exp(-np.sum(diff * diff, axis=-1) / (2 * AO_RADIUS**2))
    rise = np.einsum("gkc,gc->gk", diff, normals)
    concavity = np.sum(weight * rise, axis=1) / np.maximum(np.sum(weight, axis=1), 1e-12)
    return np.clip(1 - AO_GAIN * np.maximum(concavity, 0.0), 0.35, 1.0)

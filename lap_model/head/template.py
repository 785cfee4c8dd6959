"""The head template: ICT-FaceKit's skin, mouth and eyeballs on one fixed topology (``assets/ict_head.npz``).

Built by ``scripts/build_head_template.py`` from the upstream files (MIT licence, USC ICT; see
``assets/LICENSE-ICT-FaceKit`` and ``assets/SOURCES.md``).  Every person's head has these
vertices, polygons and UVs; only the positions change.

Frame: centimetres, x to the subject's left (the viewer's right), y up, the face looking along +z.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, cached_property
from pathlib import Path

import numpy as np

ASSET = Path(__file__).resolve().parent / "assets" / "ict_head.npz"
SKIN_PARTS = ("face", "head_neck", "mouth_socket", "eye_socket_l", "eye_socket_r")
EYE_PARTS = ("sclera_l", "iris_l", "sclera_r", "iris_r")
MATERIALS = ("skin", "sclera", "iris", "pupil", "teeth", "gums")  # the head's material slots
EYE_MATERIALS = ("sclera", "iris", "pupil")  # the materials on the eye texture (lap_model.head.eyes)
MOUTH_PARTS = ("gums_tongue", "teeth")
IRIS_HALF_ANGLE, PUPIL_HALF_ANGLE = 28.0, 9.0  # degrees from the eye's axis (an 11.7 mm iris on a 12 mm eye)
FACE_VERTICES = 9409  # the face part: vertices 0-9408
NARROW_FACE_VERTICES = 6706  # upstream's narrow face area: vertices 0-6705 (no ears, no jaw line)


@dataclass(frozen=True)
class Template:
    neutral: np.ndarray  # (V, 3) float64
    identity: np.ndarray  # (100, V, 3) float32 deltas
    expression: np.ndarray  # (53, V, 3) float32 deltas, ICT's names
    expression_names: tuple[str, ...]
    face_sizes: np.ndarray  # (F,) int64, 3 or 4
    corner_verts: np.ndarray  # (C,) int64
    corner_uvs: np.ndarray  # (C, 2) float32, the skin atlas (u < 0.5 face, u >= 0.5 back of the head)
    face_part: np.ndarray  # (F,) int64 index into part_names
    part_names: tuple[str, ...]
    landmarks68: np.ndarray  # (68,) Multi-PIE landmark vertices
    mediapipe_triangles: np.ndarray  # (468, 3) MediaPipe's landmarks on the skin
    mediapipe_barycentric: np.ndarray  # (468, 3)

    @property
    def num_vertices(self) -> int:
        return len(self.neutral)

    @cached_property
    def face_starts(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.face_sizes)[:-1]])

    @cached_property
    def vertex_part(self) -> np.ndarray:
        """(V,) the part of each vertex (the first polygon's that uses it)."""
        return vertex_parts(self.num_vertices, self.face_sizes, self.corner_verts, self.face_part)

    def part_mask(self, names) -> np.ndarray:
        """(V,) bool: the vertices of the named parts (made once per set of names)."""
        cache = self.__dict__.setdefault("_part_masks", {})
        key = tuple(names)
        if key not in cache:
            cache[key] = np.isin(self.vertex_part, [self.part_names.index(n) for n in names])
        return cache[key]

    @cached_property
    def skin(self) -> np.ndarray:
        return np.flatnonzero(self.part_mask(SKIN_PARTS))

    def polygons(self, parts=None) -> list[np.ndarray]:
        """The polygons (of the named parts) as a list of vertex-index arrays."""
        keep = np.ones(len(self.face_sizes), bool) if parts is None else np.isin(
            self.face_part, [self.part_names.index(n) for n in parts])  # fmt: skip
        return [self.corner_verts[s : s + n] for s, n, k in zip(self.face_starts, self.face_sizes, keep,
                                                                 strict=True) if k]  # fmt: skip

    def triangle_corners(self, parts=None) -> np.ndarray:
        """(T, 3) corner indices of the polygons (of the named parts) fanned into triangles."""
        keep = np.ones(len(self.face_sizes), bool) if parts is None else np.isin(
            self.face_part, [self.part_names.index(n) for n in parts])  # fmt: skip
        tris = []
        for size in (3, 4):
            starts = self.face_starts[keep & (self.face_sizes == size)]
            tris += [np.stack([starts, starts + k, starts + k + 1], 1) for k in range(1, size - 1)]
        return np.concatenate(tris).astype(np.int64)

    def triangles(self, parts=None) -> np.ndarray:
        """(T, 3) vertex indices of the polygons (of the named parts) fanned into triangles, winding kept
        (made once per set of parts: every fit and bake asks for the same few)."""
        cache = self.__dict__.setdefault("_triangles", {})
        key = None if parts is None else tuple(parts)
        if key not in cache:
            cache[key] = self.corner_verts[self.triangle_corners(parts)]
        return cache[key]

    @cached_property
    def material_slots(self) -> np.ndarray:
        """(F,) index into :data:`MATERIALS` of the template's polygons (:func:`material_slots`)."""
        t = self
        return material_slots(t.neutral, t.face_sizes, t.corner_verts, t.face_part, t.part_names)

    @cached_property
    def eye_vertex_uvs(self) -> np.ndarray:
        """(V, 2) each eyeball vertex's place in the head's eye texture (NaN for the other vertices):
        each eye's :func:`eye_polar_uvs`, the left eye (the subject's) in u [0, 0.5], the right in
        [0.5, 1].  One UV per vertex: the polar map has no seam short of the back pole."""
        out = np.full((self.num_vertices, 2), np.nan)
        for side, u0 in (("l", 0.0), ("r", 0.5)):
            eye = self.part_mask((f"sclera_{side}", f"iris_{side}"))
            centre, axis = eye_centre_axis(self.neutral, self.vertex_part, self.part_names, side)
            uv = eye_polar_uvs(self.neutral[eye], centre, axis)
            out[eye] = np.stack([u0 + 0.5 * uv[:, 0], uv[:, 1]], 1)
        return out

    def atlas_uvs(self, template_corner_verts: np.ndarray, corner_uvs: np.ndarray,
                  corner_part: np.ndarray) -> np.ndarray:  # fmt: skip
        """``corner_uvs`` (C, 2) with the eyeball corners' (by ``corner_part``, their template vertices
        ``template_corner_verts``) moved into the eye texture (:attr:`eye_vertex_uvs`): the head's UVs
        at either level of detail (ICT's own eye UVs overlap each other)."""
        eye = np.isin(corner_part, [self.part_names.index(n) for n in EYE_PARTS])
        out = np.asarray(corner_uvs, np.float32).copy()
        out[eye] = self.eye_vertex_uvs[template_corner_verts[eye]]
        return out

    @cached_property
    def head_corner_uvs(self) -> np.ndarray:
        """(C, 2) the head's UVs: the skin atlas, the mouth's tiles, and the eyes' texture."""
        return self.atlas_uvs(self.corner_verts, self.corner_uvs, np.repeat(self.face_part, self.face_sizes))

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) the unique undirected edges of all polygons, smaller index first."""
        nxt = np.arange(len(self.corner_verts)) + 1
        ends = self.face_starts + self.face_sizes
        nxt[ends - 1] = self.face_starts
        pairs = np.sort(np.stack([self.corner_verts, self.corner_verts[nxt]], 1), axis=1)
        return np.unique(pairs, axis=0)


def vertex_parts(num_vertices: int, face_sizes, corner_verts, face_part) -> np.ndarray:
    """(V,) the part of each vertex: that of the first polygon that uses it (-1: none)."""
    out = np.full(num_vertices, -1, np.int64)
    out[np.asarray(corner_verts)[::-1]] = np.repeat(face_part, face_sizes)[::-1]
    return out


def eye_centre_axis(points, part_of_vertex, part_names, side: str) -> tuple[np.ndarray, np.ndarray]:
    """(centre, unit axis) of eye ``side`` ("l" or "r"): the sclera's mean, towards the iris's mean."""
    centre = points[part_of_vertex == part_names.index(f"sclera_{side}")].mean(0)
    axis = points[part_of_vertex == part_names.index(f"iris_{side}")].mean(0) - centre
    return centre, axis / np.linalg.norm(axis)


def eye_polar_uvs(points: np.ndarray, centre: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(N, 2) eyeball points' polar map in the unit square: the pupil at the centre, the angle from the
    eye's axis as the radius (the front hemisphere fills the disc of radius 0.5, the back lies on its
    rim), the template's up (+y) towards smaller v."""
    d = points - centre
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    angle = np.arccos(np.clip(d @ axis, -1, 1))
    side_dir = np.cross(axis, [0.0, 1.0, 0.0])
    up_dir = np.cross(side_dir, axis)
    phi = np.arctan2(d @ up_dir, d @ side_dir)
    r = 0.5 * np.minimum(angle / (np.pi / 2), 1.0)
    return np.stack([0.5 + r * np.cos(phi), 0.5 - r * np.sin(phi)], axis=1)


def material_slots(points, face_sizes, corner_verts, face_part, part_names) -> np.ndarray:
    """(F,) index into :data:`MATERIALS` of polygons (``face_sizes``, ``corner_verts`` into ``points``
    (V, 3) of the neutral, ``face_part`` into ``part_names``): the skin parts 0, teeth, gums and tongue;
    each eyeball's polygons by their angle from the eye's axis (the centre of its iris): pupil, iris,
    then sclera.  Shared by both levels of detail (:mod:`.lod`)."""
    slots = np.zeros(len(face_sizes), np.int64)
    slots[face_part == part_names.index("teeth")] = MATERIALS.index("teeth")
    slots[face_part == part_names.index("gums_tongue")] = MATERIALS.index("gums")
    corner_poly = np.repeat(np.arange(len(face_sizes)), face_sizes)
    centroid = np.zeros((len(face_sizes), 3))
    np.add.at(centroid, corner_poly, points[corner_verts])
    centroid /= np.asarray(face_sizes)[:, None]
    part_of_vertex = vertex_parts(len(points), face_sizes, corner_verts, face_part)
    for side in ("l", "r"):
        polys = np.isin(face_part, [part_names.index(f"{k}_{side}") for k in ("sclera", "iris")])
        centre, axis = eye_centre_axis(points, part_of_vertex, part_names, side)
        d = centroid[polys] - centre
        cos = d @ axis / np.linalg.norm(d, axis=1)
        angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
        slots[polys] = np.where(angle < PUPIL_HALF_ANGLE, 3, np.where(angle < IRIS_HALF_ANGLE, 2, 1))
    return slots


@cache
def load_template() -> Template:
    """The vendored template (read once; deltas widened to float32)."""
    with np.load(ASSET) as d:
        return Template(
            neutral=d["neutral"].astype(np.float64),
            identity=d["identity"].astype(np.float32),
            expression=d["expression"].astype(np.float32),
            expression_names=tuple(str(n) for n in d["expression_names"]),
            face_sizes=d["face_sizes"].astype(np.int64),
            corner_verts=d["corner_verts"].astype(np.int64),
            corner_uvs=d["corner_uvs"].astype(np.float32),
            face_part=d["face_part"].astype(np.int64),
            part_names=tuple(str(n) for n in d["part_names"]),
            landmarks68=d["landmarks68"].astype(np.int64),
            mediapipe_triangles=d["mediapipe_triangles"].astype(np.int64),
            mediapipe_barycentric=d["mediapipe_barycentric"].astype(np.float64),
        )

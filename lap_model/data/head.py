"""The template head every synthetic identity is a deformation of.

MediaPipe's canonical face mesh (``assets/canonical_face_mesh.npz``) is only a mask: a face from
mid-forehead to chin and ear to ear, with the eyes and lips closed over.  To render a plausible photo
it is extended here with

* a skull: rings of vertices that leave the face oval and run over a head-shaped ellipsoid to the
  back of the head (hair is painted on them; they are *not* "face" in the ground truth);
* a neck: an elliptic cylinder under the head;
* ears: closed shells behind the face oval's side points (:mod:`ear`);
* eyes: the 14 triangles that close each eye opening get an eyeball material (sclera, iris);
* a mouth: the lips' inner contours are closed onto one seam, and a fan of triangles from a point
  inside the mouth (mouth material: cavity, teeth) appears when the jaw opens.

The skin is textured through a two-chart atlas (:mod:`head_charts`: `head_chart_uv`, `neck_chart_uv`).

Template units are MediaPipe's: centimetres, x to the viewer's right, y up, z toward the viewer.
:func:`template_to_camera` maps them into the camera frame of ``lap_model.results``.

Geometry vertices (``positions``) carry the shape.  Render vertices are geometry vertices with a
material's texture coordinates; the eye and mouth fills duplicate their contour vertices so that the
skin and the fill can each have their own texture coordinates (``render_source`` maps back).
Triangles are wound so that a front-facing triangle has ``cross(p1 - p0, p2 - p0) > 0`` in image
coordinates (u right, v down): rasterise with ``cull=+1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from .. import face_mesh as lm
from ..face_mesh import load_canonical_mesh
from .ear import EAR_CENTRE, ear_points, ear_triangles
from .head_charts import (
    NECK_AXIS_Z,
    NECK_BOTTOM,
    NECK_CHART_V,
    NECK_RADII,
    NECK_TOP,
    SKULL_CENTRE,
    SKULL_RADII,
    head_chart_uv,
    neck_chart_uv,
    on_skull,
)
from .noise import smoothstep

MATERIAL_SKIN, MATERIAL_EYE, MATERIAL_MOUTH = 0, 1, 2
NUM_MATERIALS = 3

# Where along the great circle from a face-oval vertex to the back of the head each ring sits.
RING_FRACTIONS = (0.05, 0.12, 0.2, 0.3, 0.42, 0.55, 0.7, 0.85)
RING_BLEND_END = 0.25  # the offset between the oval and the ellipsoid fades out by this fraction

NECK_SEGMENTS, NECK_RINGS = 24, 6

MOUTH_CAVITY_DEPTH = 1.5  # the mouth fan's centre lies this far behind the closed lips


@dataclass(frozen=True)
class HeadTemplate:
    positions: np.ndarray  # (G, 3) float64 geometry vertices, template units
    num_face_vertices: int  # the first 468 geometry vertices are MediaPipe's
    mouth_centre: int  # geometry index of the point inside the mouth
    ring_vertices: np.ndarray  # (36 * K,) geometry indices of the skull rings
    ring_fraction: np.ndarray  # (G,) how far along the skull a vertex is (0 on the face, 1 = back)
    ring_root: np.ndarray  # (G,) the face-oval vertex a ring vertex hangs from (-1 elsewhere)
    neck_vertices: np.ndarray  # geometry indices of the neck
    ear_vertices: np.ndarray  # geometry indices of both ears
    render_source: np.ndarray  # (R,) geometry vertex of each render vertex
    uv: np.ndarray  # (R, 2) texture coordinates in the triangle's material, (0, 0) = top-left texel
    triangles: np.ndarray  # (T, 3) render vertex indices
    material: np.ndarray  # (T,) MATERIAL_*
    is_face: np.ndarray  # (T,) True for the face proper (MediaPipe's mesh and its eye/mouth fills)

    @property
    def geometry_triangles(self) -> np.ndarray:
        return self.render_source[self.triangles]

    @property
    def num_geometry(self) -> int:
        return len(self.positions)


@cache
def head_template() -> HeadTemplate:
    """The template head (built once per process)."""
    mesh = load_canonical_mesh()
    face = _close_lips(mesh["vertices"].astype(np.float64))
    face_tris = mesh["triangles"].astype(np.int64)
    eye_tris = [_triangles_within(face_tris, lm.RIGHT_EYE), _triangles_within(face_tris, lm.LEFT_EYE)]
    mouth_tris = _triangles_within(face_tris, lm.LIPS_INNER)
    skin_tris = np.delete(face_tris, np.concatenate(eye_tris + [mouth_tris]), axis=0)

    builder = _Builder(face)
    builder.add_skin(skin_tris, is_face=True)
    mouth_centre = builder.add_point(_mouth_cavity_point(face))
    ring_vertices, ring_fraction, ring_root = _add_skull_rings(builder, face)
    neck_vertices = _add_neck(builder)
    ear_vertices = np.concatenate([_add_ear(builder, side) for side in (-1.0, 1.0)])
    for loop_ids, tris in zip((lm.RIGHT_EYE, lm.LEFT_EYE), eye_tris, strict=True):
        builder.add_fill(face_tris[tris], loop_ids, MATERIAL_EYE, _eye_uv(face, loop_ids))
    builder.add_mouth_fan(mouth_centre)

    fraction = np.zeros(len(builder.positions))
    fraction[ring_vertices] = ring_fraction
    fraction[neck_vertices] = 1.0
    fraction[ear_vertices] = 0.5
    root = np.full(len(builder.positions), -1, np.int64)
    root[ring_vertices] = ring_root
    return builder.finish(
        mouth_centre=mouth_centre,
        ring_vertices=ring_vertices,
        ring_fraction=fraction,
        ring_root=root,
        neck_vertices=neck_vertices,
        ear_vertices=ear_vertices,
    )


def _close_lips(face: np.ndarray) -> np.ndarray:
    """Move each inner upper-lip vertex and its lower partner onto their midpoint: a closed mouth.

    MediaPipe's template has the lips ~5 mm apart; a neutral synthetic face has them closed, so
    that opening the jaw is what shows the mouth cavity.
    """
    face = face.copy()
    upper, lower = np.array(lm.LIPS_INNER_UPPER), np.array(lm.LIPS_INNER_LOWER)
    middle = (face[upper] + face[lower]) / 2
    face[upper] = middle
    face[lower] = middle
    return face


def _triangles_within(triangles: np.ndarray, loop_ids) -> np.ndarray:
    """Indices of the triangles whose three corners all lie on ``loop_ids`` (the ones closing a hole)."""
    members = np.zeros(lm.NUM_VERTICES, bool)
    members[list(loop_ids)] = True
    return np.flatnonzero(members[triangles].all(axis=1))


def _mouth_cavity_point(face: np.ndarray) -> np.ndarray:
    centre = face[list(lm.LIPS_INNER)].mean(axis=0)
    return centre - np.array([0.0, 0.0, MOUTH_CAVITY_DEPTH])


def _eye_uv(face: np.ndarray, loop_ids) -> np.ndarray:
    """Eye-material coordinates of an eye contour: its frontal bounding box mapped to [0, 1]^2."""
    pts = face[list(loop_ids)]
    lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    u = (pts[:, 0] - lo[0]) / (hi[0] - lo[0])
    v = (hi[1] - pts[:, 1]) / (hi[1] - lo[1])
    return np.stack([u, v], axis=1)


def _slerp(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    """Spherical interpolation between rows of unit vectors ``a`` and the unit vector ``b``."""
    cos = np.clip(a @ b, -1.0, 1.0)
    angle = np.arccos(cos)[:, None]
    sin = np.sin(angle)
    return (np.sin((1 - t) * angle) * a + np.sin(t * angle) * b) / sin


def _add_skull_rings(builder: _Builder, face: np.ndarray):
    """Rings of vertices from the face oval over the skull ellipsoid toward the back of the head."""
    oval = np.array(lm.FACE_OVAL)
    start = (face[oval] - SKULL_CENTRE) / SKULL_RADII
    start /= np.linalg.norm(start, axis=1, keepdims=True)
    back = np.array([0.0, 0.0, -1.0])
    offset = face[oval] - on_skull(start)
    previous = oval
    ring_ids, fractions, roots = [], [], []
    for t in RING_FRACTIONS:
        ring = on_skull(_slerp(start, back, t)) + offset * (1 - smoothstep(t / RING_BLEND_END))
        ids = builder.add_points(ring)
        builder.add_band(previous, ids, outward_from=SKULL_CENTRE)
        ring_ids.append(ids)
        fractions.append(np.full(len(ids), t))
        roots.append(oval)
        previous = ids
    return np.concatenate(ring_ids), np.concatenate(fractions), np.concatenate(roots)


def _add_neck(builder: _Builder) -> np.ndarray:
    angles = np.linspace(0, 2 * np.pi, NECK_SEGMENTS, endpoint=False)
    rings = []
    for y in np.linspace(NECK_TOP, NECK_BOTTOM, NECK_RINGS):
        pts = np.stack(
            [
                NECK_RADII[0] * np.sin(angles),
                np.full_like(angles, y),
                NECK_AXIS_Z + NECK_RADII[1] * np.cos(angles),
            ],
            axis=1,
        )
        rings.append(builder.add_points(pts, chart=neck_chart_uv))
    for upper, lower in zip(rings[:-1], rings[1:], strict=True):
        builder.add_band(upper, lower, outward_from=None, axis_z=NECK_AXIS_Z)
    return np.concatenate(rings)


def _add_ear(builder: _Builder, side: float) -> np.ndarray:
    points, uv = ear_points(side, NECK_CHART_V)
    ids = builder.add_points(points, chart=lambda _pts: uv)
    centre = EAR_CENTRE * np.array([side, 1.0, 1.0])
    tris = ids[ear_triangles()]
    pos = np.asarray(builder.positions)
    builder._add(_orient(tris, pos, pos[tris].mean(axis=1) - centre), MATERIAL_SKIN, False)
    return ids


class _Builder:
    """Accumulates geometry vertices, render vertices and triangles."""

    def __init__(self, face: np.ndarray):
        self.positions = [p for p in face]
        self.render_source: list[int] = list(range(len(face)))
        self.uv: list[np.ndarray] = list(head_chart_uv(face))
        self.triangles: list[np.ndarray] = []
        self.material: list[np.ndarray] = []
        self.is_face: list[np.ndarray] = []

    def add_points(self, points: np.ndarray, chart=head_chart_uv) -> np.ndarray:
        first = len(self.positions)
        assert first == len(self.render_source), "fills must be added after every geometry vertex"
        self.positions.extend(points)
        self.render_source.extend(range(first, first + len(points)))
        self.uv.extend(chart(points))
        return np.arange(first, first + len(points))

    def add_point(self, point: np.ndarray) -> int:
        """A lone vertex.  It gets a render vertex too (unused by any skin triangle) so that geometry
        and render indices stay equal for every vertex that is not a fill duplicate."""
        return int(self.add_points(point[None])[0])

    def add_skin(self, triangles: np.ndarray, is_face: bool) -> None:
        """MediaPipe's own triangles: already outward (counter-clockwise seen from the front)."""
        self._add(np.asarray(triangles)[:, [0, 2, 1]], MATERIAL_SKIN, is_face)

    def _add(self, render_tris: np.ndarray, material: int, is_face: bool) -> None:
        self.triangles.append(np.asarray(render_tris, np.int64).reshape(-1, 3))
        self.material.append(np.full(len(self.triangles[-1]), material, np.uint8))
        self.is_face.append(np.full(len(self.triangles[-1]), is_face))

    def add_band(self, inner: np.ndarray, outer: np.ndarray, outward_from, axis_z=None) -> None:
        """Triangles joining two closed loops of equal length, wound to face away from the head."""
        nxt = np.roll(np.arange(len(inner)), -1)
        a, b, c, d = inner, inner[nxt], outer, outer[nxt]
        tris = np.concatenate([np.stack([a, b, c], 1), np.stack([b, d, c], 1)])
        pos = np.asarray(self.positions)
        centroid = pos[tris].mean(axis=1)
        if outward_from is not None:
            outward = centroid - outward_from
        else:  # a vertical cylinder: away from its axis
            outward = centroid - np.array([0.0, 0.0, axis_z])
            outward[:, 1] = 0.0
        self._add(_orient(tris, pos, outward), MATERIAL_SKIN, False)

    def add_fill(self, triangles: np.ndarray, loop_ids, material: int, loop_uv: np.ndarray) -> None:
        """Re-emit the triangles closing a hole with duplicated corners carrying ``material`` uvs."""
        first = len(self.render_source)
        self.render_source.extend(loop_ids)
        self.uv.extend(loop_uv)
        remap = {g: first + i for i, g in enumerate(loop_ids)}
        render_tris = np.vectorize(remap.__getitem__)(triangles)
        pos = np.asarray(self.positions)
        self._add(
            _orient(render_tris - first, pos[list(loop_ids)], np.array([0, 0, 1.0])) + first, material, True
        )

    def add_mouth_fan(self, centre: int) -> None:
        """Triangles from the mouth's inner point to each edge of the (closed) inner-lip contour."""
        contour = list(lm.LIPS_INNER)
        pos = np.asarray(self.positions)
        upper = set(lm.LIPS_INNER_UPPER)
        # Mouth material: u across the mouth, v = 0 on the upper lip, 1 on the lower, 0.5 inside.
        xs = pos[contour, 0]
        u = (xs - xs.min()) / (xs.max() - xs.min())
        v = np.array([0.0 if g in upper else 1.0 for g in contour])
        corners = (contour[0], lm.LIPS_INNER_UPPER[-1])
        v[[contour.index(c) for c in corners]] = 0.5
        first = len(self.render_source)
        self.render_source.extend(contour + [centre])
        self.uv.extend(np.stack([u, v], 1))
        self.uv.append(np.array([0.5, 0.5]))
        n = len(contour)
        ring = np.arange(n)
        tris = np.stack([ring, np.roll(ring, -1), np.full(n, n)], axis=1)
        # The fan is flat when the mouth is closed; orient it with the jaw open by a few millimetres.
        probe = pos[contour + [centre]].copy()
        lower = [i for i, g in enumerate(contour) if g not in upper and g not in corners]
        probe[lower, 1] -= 1.0
        self._add(_orient(tris, probe, np.array([0, 0, 1.0])) + first, MATERIAL_MOUTH, True)

    def finish(self, **fields) -> HeadTemplate:
        return HeadTemplate(
            positions=np.asarray(self.positions, np.float64),
            num_face_vertices=lm.NUM_VERTICES,
            render_source=np.asarray(self.render_source, np.int64),
            uv=np.asarray(self.uv, np.float64),
            triangles=np.concatenate(self.triangles),
            material=np.concatenate(self.material),
            is_face=np.concatenate(self.is_face),
            **fields,
        )


def _orient(tris: np.ndarray, positions: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """Flip triangles so their template normal points along ``outward``, then reverse every winding.

    A template normal toward the viewer (+z, y up) becomes, once y is flipped to point down in the
    image, a positive ``cross`` in (u, v): reversing the winding here is what makes ``cull=+1`` keep
    front faces.
    """
    p = positions[tris]
    normal = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    flip = np.sum(normal * outward, axis=-1) < 0
    tris = tris.copy()
    tris[flip] = tris[flip][:, [0, 2, 1]]
    return tris[:, [0, 2, 1]]


def template_to_camera(points: np.ndarray, scale: float, offset: np.ndarray) -> np.ndarray:
    """Template units (y up, z toward the viewer) -> camera frame (y down, z away).

    p_cam = offset + s (x, -y, -z).

    A rotation by 180 degrees about x and a uniform scale: handedness and windings are preserved
    (the image-space flip is accounted for in :func:`_orient`).
    """
    return offset + scale * points * np.array([1.0, -1.0, -1.0])

"""A reconstruction -> the full head: fitted, deformed to LAP's depth, shape keys, eyes, texture.

The head lies in the frame of the face relief (:class:`lap_model.results.MeshArrays`): the canonical
camera (x right, y down, z away) scaled by the relief's ``scale``, so both assets overlay exactly.

1. Landmarks: the target photo's 468 MediaPipe landmarks brought into the canonical frame by the
   landmark prior (:func:`lap_model.prior.photo_prior`) and, with two photos or more, the set's
   per-vertex median (the aggregated landmarks) as a second set with its own expression weights.
2. :func:`.fit.fit_head`: similarity, identity modes and bounded ARKit weights, with depth rows
   from the personalised depth ``rec.depth`` inside the face mask.
3. :func:`.deform.residual_field`: the face follows the depth and the landmarks exactly; the rest of
   the head follows smoothly.  The residual goes onto the neutral identity, so the head is neutral
   and its shape keys at the fitted weights give the photo's expression.
4. :func:`.bake.bake_texture`: the photo texture into the head's UV atlas.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from . import bake, deform, eyes
from .arkit import shape_key_names
from .fit import FitOptions, arkit_basis, fit_head, vertices
from .template import MATERIALS, NARROW_FACE_VERTICES, SKIN_PARTS, load_template

PRIOR_SIZE = 64  # the landmark prior's canonical frame (lap_model.prior.PRIOR_SIZE)
# The face mask's feather, pixels, for the depth rows and the texture alike: a 5 % feather painted the
# skin tone over the face's outline in the front view and let the outline drift from LAP's depth.
RIM_PX = 1.5


@dataclass(frozen=True)
class HeadArrays:
    """A full head on the template's fixed topology (numpy only; the camera convention of
    :mod:`lap_model.results`, scaled like the face relief)."""

    vertices: np.ndarray  # (V, 3) float32, the neutral head
    face_sizes: np.ndarray  # (F,) int32, 3 or 4 corners
    corner_verts: np.ndarray  # (C,) int32
    corner_uvs: np.ndarray  # (C, 2) float32, (0, 0) at the bottom-left of ``texture`` (eyes: ``eye_texture``)
    face_part: np.ndarray  # (F,) int32, index into ``part_names``
    part_names: tuple[str, ...]
    material_slot: np.ndarray  # (F,) int32, index into ``materials``
    materials: tuple[str, ...]  # "skin", "sclera", "iris", "pupil"
    shape_key_names: tuple[str, ...]  # ARKit names (51: no tongueOut)
    shape_key_deltas: np.ndarray  # (K, V, 3) float32, in the frame of ``vertices``
    expression_weights: np.ndarray  # (K,) float32 in [0, 1], the target photo's expression
    identity: np.ndarray  # (100,) float32 identity coefficients
    texture: np.ndarray | None  # (H, 2H, 3) float32 in [0, 1], the skin atlas; None: not baked
    colours: dict[str, tuple[float, float, float]]  # display values of the materials besides the skin
    eye_texture: np.ndarray | None  # (E, 2E, 3) float32 in [0, 1], both eyes (lap_model.head.eyes)
    scale: float  # mesh units per model unit (the face relief's)
    landmark_rms_cm: float  # the parametric fit's landmark residual, template centimetres
    expression_source: str = "landmarks"  # "mediapipe" (FaceLandmarker's blendshapes) or "landmarks"
    detail: str = "full"  # the level of detail, lap_model.head.lod.DETAILS
    timings: dict[str, float] = field(default_factory=dict)


def canonical_to_camera(points: np.ndarray, fov_deg: float, rot_center_depth: float,
                        size: int = PRIOR_SIZE) -> np.ndarray:  # fmt: skip
    """(P, 3) canonical pixel-3D landmarks at ``size`` -> canonical camera points (model units)."""
    from .. import camera

    f, c = camera.focal_length(size, fov_deg), (size - 1) / 2
    z = rot_center_depth + points[:, 2] / f
    return np.stack([(points[:, 0] - c) / f * z, (points[:, 1] - c) / f * z, z], 1)


def canonical_landmarks(points: np.ndarray, size: int) -> np.ndarray:
    """(468, 3) a photo's landmarks (its pixels at side ``size``) in the canonical frame at the prior's
    size: the landmark prior's framing (:func:`lap_model.prior.frame_landmarks`), without its depth."""
    from ..prior import frame_landmarks, to_canonical

    scaled = np.asarray(points, np.float64)[:468] * (PRIOR_SIZE / size)
    return to_canonical(scaled, frame_landmarks(scaled))


def landmark_sets(rec) -> list[np.ndarray]:
    """The target's canonical landmarks (camera points), then the set's median when 2+ photos have them."""
    marks = [c.landmarks_crop for c in rec.crops]
    if marks[rec.target_index] is None:
        return []
    canon = [canonical_landmarks(m, rec.resolution) for m in marks if m is not None]
    sets = [canon[sum(m is not None for m in marks[: rec.target_index])]]
    if len(canon) >= 2:
        sets.append(np.median(np.stack(canon), axis=0))
    return [canonical_to_camera(s, rec.fov_deg, rec.rot_center_depth) for s in sets]


def depth_map(rec) -> deform.DepthMap:
    mask = np.isfinite(rec.depth)
    if rec.face_mask is not None:
        mask &= rec.face_mask
    return deform.DepthMap(np.nan_to_num(rec.depth, nan=0.0), mask, rec.fov_deg, rim_px=RIM_PX)


EXPRESSIONS = ("auto", "mediapipe", "landmarks")


def photo_expression(rec, source: str) -> tuple[np.ndarray | None, str]:
    """(the target photo's 51 weights from MediaPipe's blendshapes or None, the source used).

    "auto": MediaPipe's blendshapes on the target crop when it finds the face there, else the
    landmark fit; "landmarks": always the landmark fit; "mediapipe": the blendshapes or an error."""
    if source not in EXPRESSIONS:
        from ..errors import ConfigError

        raise ConfigError(f"unknown expression source {source!r}; choose one of {', '.join(EXPRESSIONS)}")
    if source == "landmarks":
        return None, "landmarks"
    from .blendshapes import blendshape_weights

    weights = blendshape_weights(rec.image)
    if weights is None and source == "mediapipe":
        from ..errors import NoFaceError

        raise NoFaceError(rec.crops[rec.target_index].path, "FaceLandmarker found no face in the crop")
    return weights, "mediapipe" if weights is not None else "landmarks"


def fit_reconstruction(rec, opts: FitOptions | None = None, expression: str = "auto"):
    """(the parametric fit, the template-frame neutral head (identity + residual) (V, 3), the
    expression's source: "mediapipe" or "landmarks", see :func:`photo_expression`)."""
    template = load_template()
    sets = landmark_sets(rec)
    if not sets:
        from ..errors import NoFaceError

        path = rec.crops[rec.target_index].path
        raise NoFaceError(path, "MediaPipe found no face landmarks, so no head can be fitted")
    dmap = depth_map(rec)
    weights, source = photo_expression(rec, expression)
    fit = fit_head(sets, deform.depth_row_maker(dmap, template), opts, template, weights)
    posed = vertices(template, fit.identity, fit.expressions[0])
    normals = deform.vertex_normals(posed, template.triangles(("face",)))
    rows = deform.depth_targets(dmap, fit.pose, posed, normals, np.arange(NARROW_FACE_VERTICES))
    field = deform.residual_field(template, posed, fit.pose.inverse(sets[0]), rows)
    return fit, vertices(template, fit.identity) + field, source


def build_head(
    rec, scale: float, texture_size: int | None = 1024, opts: FitOptions | None = None, expression="auto"
) -> HeadArrays:
    """The full head of reconstruction ``rec`` in the face relief's frame (``scale`` its mesh units
    per model unit); ``texture_size`` the atlas height (None: no texture); ``expression`` where the
    photo's weights come from (:func:`photo_expression`)."""
    template, timings = load_template(), {}
    begun = started = time.perf_counter()
    fit, neutral, source = fit_reconstruction(rec, opts, expression)
    timings["head fit"] = time.perf_counter() - started
    pose, basis = fit.pose, arkit_basis(template)
    neutral_cam = pose.apply(neutral)
    deltas = pose.scale * (basis @ pose.rotation.T.astype(np.float32))
    texture, colours, eye_texture = None, dict(eyes.DEFAULT_COLOURS), None
    if texture_size:
        started = time.perf_counter()
        texture, colours, eye_texture = _bake(
            rec, template, neutral_cam + np.tensordot(fit.expressions[0], deltas, 1), texture_size
        )
        timings["head bake"] = time.perf_counter() - started
    timings["head"] = time.perf_counter() - begun
    return HeadArrays(
        vertices=(neutral_cam * scale).astype(np.float32),
        face_sizes=template.face_sizes.astype(np.int32), corner_verts=template.corner_verts.astype(np.int32),
        corner_uvs=template.head_corner_uvs, face_part=template.face_part.astype(np.int32),
        part_names=template.part_names, material_slot=template.material_slots.astype(np.int32),
        materials=MATERIALS, shape_key_names=shape_key_names(),
        shape_key_deltas=(deltas * scale).astype(np.float32),
        expression_weights=fit.expressions[0].astype(np.float32), identity=fit.identity.astype(np.float32),
        texture=texture, colours=colours, eye_texture=eye_texture, scale=float(scale),
        landmark_rms_cm=fit.landmark_rms, expression_source=source, timings=timings,
    )  # fmt: skip


def _bake(rec, template, posed_cam: np.ndarray, size: int):
    source = rec.texture if rec.texture is not None else rec.albedo
    normals = deform.vertex_normals(posed_cam, template.triangles(SKIN_PARTS))
    dmap = depth_map(rec)
    texture = bake.bake_texture(posed_cam, normals, source, dmap.depth, dmap.weight_map(), rec.fov_deg, size)
    colours = eyes.material_colours(posed_cam, source, dmap.depth, rec.fov_deg)
    return texture, colours, eyes.bake_eyes(posed_cam, source, dmap.depth, rec.fov_deg, colours)

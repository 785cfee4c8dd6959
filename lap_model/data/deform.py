"""Smooth deformation fields: how synthetic identities differ, and how a face moves in a photo.

Identity shape = template + sum_k c_k * sigma_k * F_k + a random low-frequency asymmetry, with c_k
~ N(0, 1) clipped to +-2.5.  Each F_k is a displacement field over every geometry vertex of the
template head (face, skull rings, neck), built from Gaussian bumps around anatomical landmarks, so
neighbouring vertices always move together and the skull follows the face.  sigma_k is in
template units (cm) and was set by eye so that +-2 sigma stays within what people look like.

Expressions (per photo) are fields too, except the jaw, which rotates about a hinge near the ears.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from .. import face_mesh as lm
from .head import HeadTemplate, head_template
from .noise import smoothstep

COEFF_CLIP = 2.5
SHAPE_VARIATION = 1.3  # a global gain on every sigma below, set by eye on contact sheets
ASYMMETRY_BUMPS = 4
ASYMMETRY_SIGMA = 0.12  # cm, per bump
JAW_HINGE = np.array([1.0, -3.0])  # (y, z) of the jaw's rotation axis (along x), near the ears
JAW_MAX_DEG = 22.0
MOUTH_SEAM_Y = -4.25


@dataclass(frozen=True)
class FieldBasis:
    names: tuple[str, ...]
    fields: np.ndarray  # (K, G, 3) template units per unit coefficient
    sigma: np.ndarray  # (K,) natural size of each coefficient


def _bump(p: np.ndarray, centre, sigma) -> np.ndarray:
    """Anisotropic Gaussian bump exp(-|(p - centre) / sigma|^2 / 2); sigma may be a 3-vector."""
    d = (p - np.asarray(centre, float)) / np.asarray(sigma, float)
    return np.exp(-0.5 * np.sum(d * d, axis=-1))


def _mirrored_bump(p: np.ndarray, centre, sigma) -> np.ndarray:
    """A bump at ``centre`` plus its mirror image across x = 0 (both sides of the face)."""
    mirror = np.asarray(centre, float) * np.array([-1.0, 1.0, 1.0])
    return _bump(p, centre, sigma) + _bump(p, mirror, sigma)


def _vec(*components) -> np.ndarray:
    return np.stack(components, axis=-1)


def _front(p: np.ndarray) -> np.ndarray:
    """1 on the face and the front of the skull, fading to 0 toward the back of the head."""
    return smoothstep((p[:, 2] + 8.0) / 6.0)


def _centroid(p: np.ndarray, ids) -> np.ndarray:
    return p[list(ids)].mean(axis=0)


@cache
def identity_basis() -> FieldBasis:
    t = head_template()
    p = t.positions
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    zero = np.zeros_like(x)
    one = np.ones_like(x)
    side = np.sign(x)
    eye = _centroid(p, lm.LEFT_EYE)  # the subject's left eye (x > 0); mirrored bumps cover both
    brow = _centroid(p, lm.LEFT_BROW)
    front = _front(p)
    lower = smoothstep((-3.0 - y) / 5.0) * front
    skull = smoothstep(t.ring_fraction / 0.5)
    skull[t.neck_vertices] = 0.0
    seam = MOUTH_SEAM_Y
    fields = {
        "nose_length": (0.35, _vec(zero, -_bump(p, (0, -1.2, 6.5), (1.8, 1.6, 2.5)), zero)),
        "nose_width": (0.25, _vec(x / 1.6 * _bump(p, (0, -1.3, 5.3), (2.0, 1.4, 2.5)), zero, zero)),
        "nose_projection": (0.45, _vec(zero, zero, _bump(p, (0, -0.5, 7.0), (1.3, 2.0, 2.5)))),
        "nose_bridge": (0.3, _vec(zero, zero, _bump(p, (0, 2.2, 6.0), (1.0, 1.5, 2.0)))),
        "nose_tip_up": (0.25, _vec(zero, _bump(p, (0, -1.2, 7.3), 1.0), zero)),
        "eye_spacing": (0.25, _vec(side * _mirrored_bump(p, eye, 1.6), zero, zero)),
        "eye_size": (0.15, (p - eye * _side_mirror(x)) / 1.5 * _mirrored_bump(p, eye, 1.2)[:, None]),
        "eye_depth": (0.3, _vec(zero, zero, -_mirrored_bump(p, eye, 1.5))),
        "eye_height": (0.25, _vec(zero, _mirrored_bump(p, eye, 2.0), zero)),
        "brow_ridge": (0.3, _vec(zero, zero, _mirrored_bump(p, brow + [0, 0.2, 0], (2.4, 1.0, 2.0)))),
        "brow_height": (0.25, _vec(zero, _mirrored_bump(p, brow, (2.2, 0.9, 2.0)), zero)),
        "cheek_fullness": (0.4, _mirrored_bump(p, (4.5, -2.0, 3.5), 2.2)[:, None] * _vec(side * 0.6, zero, one * 0.8)),  # noqa: E501
        "cheekbones": (0.35, _mirrored_bump(p, (5.8, 0.8, 2.2), 1.6)[:, None] * _vec(side * 0.8, zero, one * 0.6)),  # noqa: E501
        "jaw_width": (0.5, _vec(x / 6.0 * lower, zero, zero)),
        "chin_length": (0.5, _vec(zero, -smoothstep((-5.0 - y) / 3.0) * front, zero)),
        "chin_projection": (0.4, _vec(zero, zero, _bump(p, (0, -8.5, 4.5), (2.5, 1.8, 3.0)))),
        "chin_width": (0.2, _vec(x / 2.0 * _bump(p, (0, -8.5, 4.5), (3.0, 2.0, 3.0)), zero, zero)),
        "mouth_width": (0.2, _vec(x / 2.4 * _bump(p, (0, seam, 5.0), (2.4, 1.2, 2.0)), zero, zero)),
        "lip_fullness": (0.25, _bump(p, (0, seam, 5.0), (2.0, 1.0, 2.0))[:, None]
                         * _vec(zero, np.clip((y - seam) / 1.0, -1, 1), zero + 0.5)),
        "mouth_height": (0.3, _vec(zero, _bump(p, (0, seam, 5.0), (2.5, 1.6, 3.0)), zero)),
        "forehead_slope": (0.4, _vec(zero, zero, -np.maximum(y - 4.0, 0.0) / 4.0 * smoothstep(z / 3.0))),
        "face_width": (0.4, _vec(x * 0.1, zero, zero)),
        "face_height": (0.4, _vec(zero, y * 0.1 * front, zero)),
        "face_depth": (0.6, _vec(zero, zero, np.maximum(z, 0.0) * 0.1)),
        "midface_length": (0.3, _vec(zero, -np.clip((2.6 - y) / 6.9, 0.0, 1.0) * front, zero)),
        "head_length": (0.6, _vec(zero, zero, -skull)),
        "head_width": (0.4, _vec(x / 8.0 * skull, zero, zero)),
    }  # fmt: skip
    names = tuple(fields)
    return FieldBasis(
        names=names,
        fields=np.stack([fields[n][1] for n in names]).astype(np.float64),
        sigma=np.array([fields[n][0] for n in names]),
    )


def _side_mirror(x: np.ndarray) -> np.ndarray:
    """(K, 3) multipliers that mirror a left-side centre onto the right side where x < 0."""
    return np.stack([np.where(x < 0, -1.0, 1.0), np.ones_like(x), np.ones_like(x)], axis=1)


def sample_identity_shape(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(coefficients (K,), displacement (G, 3)) of one identity, asymmetry included."""
    basis = identity_basis()
    coeffs = np.clip(rng.standard_normal(len(basis.names)), -COEFF_CLIP, COEFF_CLIP)
    displacement = np.tensordot(coeffs * basis.sigma * SHAPE_VARIATION, basis.fields, axes=1)
    return coeffs, displacement + _asymmetry(rng)


def _asymmetry(rng: np.random.Generator) -> np.ndarray:
    """A few random smooth bumps on one side of the face only: faces are never quite symmetric."""
    p = head_template().positions
    face = p[: lm.NUM_VERTICES]
    out = np.zeros_like(p)
    for _ in range(ASYMMETRY_BUMPS):
        centre = face[rng.integers(len(face))]
        push = rng.standard_normal(3) * ASYMMETRY_SIGMA
        out += _bump(p, centre, rng.uniform(1.5, 3.0))[:, None] * push
    return out


# ---------------------------------------------------------------------------------------------
# Expressions


@dataclass(frozen=True)
class Expression:
    smile: float = 0.0  # -0.3 (frown) .. 1
    jaw_open: float = 0.0  # 0 .. 1 (JAW_MAX_DEG)
    right_eye_close: float = 0.0  # 0 .. 1, subject's right
    left_eye_close: float = 0.0
    brow_raise: float = 0.0  # -0.5 .. 1

    def as_array(self) -> np.ndarray:
        return np.array(
            [self.smile, self.jaw_open, self.right_eye_close, self.left_eye_close, self.brow_raise]
        )


NEUTRAL = Expression()


@dataclass(frozen=True)
class ExpressionFields:
    smile: np.ndarray  # (G, 3)
    right_eye_close: np.ndarray
    left_eye_close: np.ndarray
    brow_raise: np.ndarray
    jaw_weight: np.ndarray  # (G,) how much of the jaw rotation each vertex follows


@cache
def expression_fields() -> ExpressionFields:
    t = head_template()
    p = t.positions
    x = p[:, 0]
    side = np.sign(x)
    corner = p[lm.MOUTH_LEFT_CORNER]
    eye = _centroid(p, lm.LEFT_EYE)
    brow = _centroid(p, lm.LEFT_BROW)
    smile = (
        _mirrored_bump(p, corner, 1.0)[:, None] * np.stack([side * 0.35, 0.45 + 0 * x, -0.25 + 0 * x], 1)
        + _mirrored_bump(p, (3.8, -2.2, 4.0), 1.6)[:, None]
        * np.stack([side * 0.1, 0.25 + 0 * x, 0.2 + 0 * x], 1)
        + _mirrored_bump(p, eye + [0, -0.6, 0], 0.6)[:, None] * np.array([0.0, 0.12, 0.0])
    )
    brow_raise = _mirrored_bump(p, brow, (2.5, 1.2, 2.0))[:, None] * np.array([0.0, 0.5, 0.0])
    return ExpressionFields(
        smile=smile,
        right_eye_close=_eyelid_field(t, lm.RIGHT_EYE_UPPER, lm.RIGHT_EYE_LOWER),
        left_eye_close=_eyelid_field(t, lm.LEFT_EYE_UPPER, lm.LEFT_EYE_LOWER),
        brow_raise=brow_raise,
        jaw_weight=_jaw_weight(t),
    )


def _eyelid_field(t: HeadTemplate, upper, lower) -> np.ndarray:
    """Upper lid onto the lower lid (closed at 1); the skin above the lid follows with a falloff."""
    p = t.positions
    up, low = np.array(upper[1:-1]), np.array(lower[1:-1])
    drop = p[low] - p[up]  # (n, 3) per upper-lid vertex
    field = np.zeros_like(p)
    face = np.arange(lm.NUM_VERTICES)
    dist = np.linalg.norm(p[face, None, :] - p[None, up, :], axis=-1)  # (468, n)
    nearest = dist.argmin(axis=1)
    above = p[face, 1] > p[up[nearest], 1] - 1e-6
    falloff = np.exp(-0.5 * (dist.min(axis=1) / 0.45) ** 2) * above
    field[face] = drop[nearest] * falloff[:, None] * 0.6
    field[up] = drop * 0.97  # stop just short of the lower lid: no zero-area flip
    field[list(lower)] = 0.0
    return field


def _jaw_weight(t: HeadTemplate) -> np.ndarray:
    """1 below the mouth seam (lower lip, chin, jaw), 0 above, sharp at the lips and soft at the cheeks."""
    p = t.positions
    x, y = p[:, 0], p[:, 1]
    half_width = 0.3 + 2.2 * smoothstep((np.abs(x) - 2.0) / 3.0)
    weight = smoothstep((MOUTH_SEAM_Y - y + half_width) / (2 * half_width))
    weight *= smoothstep((p[:, 2] + 4.0) / 3.0)  # the back of the head stays put
    weight[list(lm.LIPS_INNER_UPPER)] = 0.0
    weight[list(lm.LIPS_INNER_LOWER[1:-1])] = 1.0
    weight[[lm.LIPS_INNER_UPPER[0], lm.LIPS_INNER_UPPER[-1]]] = 0.5
    weight[t.mouth_centre] = 0.5
    rings = t.ring_vertices
    weight[rings] = weight[t.ring_root[rings]] * (1 - smoothstep(t.ring_fraction[rings] / 0.6))
    weight[t.neck_vertices] = 0.0
    return weight


def apply_expression(positions: np.ndarray, expression: Expression) -> np.ndarray:
    """Deform identity ``positions`` (G, 3), template units, by ``expression``."""
    if expression == NEUTRAL:
        return positions
    f = expression_fields()
    out = (
        positions
        + expression.smile * f.smile
        + expression.right_eye_close * f.right_eye_close
        + expression.left_eye_close * f.left_eye_close
        + expression.brow_raise * f.brow_raise
    )
    if expression.jaw_open > 0:
        out = _rotate_jaw(out, f.jaw_weight * np.radians(JAW_MAX_DEG) * expression.jaw_open)
    return out


def _rotate_jaw(p: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotate each vertex about the hinge axis (parallel to x) by its own angle: down and back."""
    dy, dz = p[:, 1] - JAW_HINGE[0], p[:, 2] - JAW_HINGE[1]
    cos, sin = np.cos(angle), np.sin(angle)
    out = p.copy()
    out[:, 1] = JAW_HINGE[0] + dy * cos - dz * sin
    out[:, 2] = JAW_HINGE[1] + dy * sin + dz * cos
    return out

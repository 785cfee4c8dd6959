"""Fit the head template to a person: a similarity, identity modes, bounded expression weights.

Targets are 3D points in one frame (the canonical camera of a reconstruction, model units; any frame
works): one or more sets of MediaPipe's 468 landmarks and, optionally, depth constraints (points on
the surface the face should pass through, see :mod:`.deform`).  The fit works in the template's own
frame (centimetres), so its regularisers do not depend on the target's units:

    y = R^T (target - t) / s
    min_{alpha, beta_j}  sum_j |P0 + I alpha + E beta_j - y_j|^2 + w_d |depth rows|^2
                         + reg_id |alpha|^2 + reg_ex sum_j |beta_j|^2,    0 <= beta_j <= 1

alternating with the similarity (s, R, t) on the rigid landmarks.  Each landmark set j gets its own
expression weights beta_j, the identity alpha is shared: a smile goes into beta, not into alpha.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .arkit import arkit_deltas, shape_key_names
from .correspondence import apply_similarity, sample, similarity
from .template import FACE_VERTICES, Template, load_template


@dataclass(frozen=True)
class FitOptions:
    identity_reg: float = 0.1  # cm^2 per unit coefficient^2: ICT's modes are N(0, 1) principal components
    expression_reg: float = 0.05
    iterations: int = 4
    depth_weight: float = 0.3  # a depth row's weight beside a landmark coordinate's 1
    num_identity: int = 100
    # ICT's eyeLook shapes move the lids alone (the eyeballs stay), and the 468 landmarks carry no
    # gaze: fitting them only turns eyelid shapes of the person into gaze; they stay 0.
    fixed: tuple[str, ...] = tuple(f"eyeLook{d}{s}" for s in ("Left", "Right") for d in ("Down", "In", "Out", "Up"))  # noqa: E501
    # a person's eye aperture is mostly their own: eyeWide pays more before it moves
    heavier: tuple[tuple[str, float], ...] = (("eyeWideLeft", 20.0), ("eyeWideRight", 20.0))

    # shapes that undo each other: both at once only fit noise, so their product pays (reg * b1 * b2 * 2)
    opposed: tuple[tuple[str, str], ...] = (
        ("jawLeft", "jawRight"), ("mouthLeft", "mouthRight"),
        ("eyeWideLeft", "eyeSquintLeft"), ("eyeWideRight", "eyeSquintRight"),
        ("eyeWideLeft", "eyeBlinkLeft"), ("eyeWideRight", "eyeBlinkRight"),
    )  # fmt: skip
    opposed_reg: float = 0.5

    def expression_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(upper bound (51,), regulariser (51, 51)) of the ARKit weights: b^T reg b is added."""
        names = shape_key_names()
        upper = np.array([0.0 if n in self.fixed else 1.0 for n in names])
        reg = np.diag(np.full(len(names), self.expression_reg))
        for name, factor in self.heavier:
            reg[names.index(name), names.index(name)] *= factor
        for a, b in self.opposed:
            reg[names.index(a), names.index(b)] = reg[names.index(b), names.index(a)] = self.opposed_reg
        return upper, reg


@dataclass(frozen=True)
class Similarity:
    scale: float
    rotation: np.ndarray  # (3, 3)
    shift: np.ndarray  # (3,): target = scale * rotation @ template + shift

    def apply(self, points: np.ndarray) -> np.ndarray:
        return apply_similarity(points, self.scale, self.rotation, self.shift)

    def inverse(self, points: np.ndarray) -> np.ndarray:
        return (np.asarray(points, np.float64) - self.shift) @ self.rotation / self.scale


@dataclass(frozen=True)
class HeadFit:
    pose: Similarity  # template frame -> target frame
    identity: np.ndarray  # (K,) identity coefficients
    expressions: np.ndarray  # (J, 51) ARKit weights of each landmark set, in [0, 1]
    landmark_rms: float  # RMS landmark residual, template centimetres
    timings: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class DepthRows:
    """Linear depth constraints in the template frame: vertices ``index`` should reach ``target``
    along ``direction`` (the camera ray: only the depth is known, not where along the surface)."""

    index: np.ndarray  # (D,) vertex indices
    target: np.ndarray  # (D, 3) template-frame points
    weight: np.ndarray  # (D,) in [0, 1]
    direction: np.ndarray  # (D, 3) unit template-frame ray directions


def arkit_basis(template: Template) -> np.ndarray:
    """(51, V, 3) the ARKit shape keys' deltas (cached on the template object)."""
    cached = getattr(template, "_arkit", None)
    if cached is None:
        cached = arkit_deltas(template.expression, template.expression_names)
        object.__setattr__(template, "_arkit", cached)
    return cached


def landmark_bases(template: Template, num_identity: int):
    """(P0 (468, 3), I (K, 468, 3), E (51, 468, 3)) of the landmarks on the template (cached on it)."""
    cache = template.__dict__.setdefault("_landmark_bases", {})
    if num_identity not in cache:
        tri, bary = template.mediapipe_triangles, template.mediapipe_barycentric
        p0 = sample(template.neutral, tri, bary)
        ident = sample(template.identity[:num_identity], tri, bary)
        cache[num_identity] = (p0, ident, sample(arkit_basis(template), tri, bary))
    return cache[num_identity]


def rigid_landmarks(p0: np.ndarray) -> np.ndarray:
    """Landmarks that expressions barely move: above the nose base (MediaPipe 2), outside the eyelids."""
    from_eyes = np.abs(p0[:, 1] - p0[[33, 263], 1].mean())
    return np.flatnonzero((p0[:, 1] > p0[2, 1]) & (from_eyes > 0.8))


@dataclass(frozen=True)
class Normal:
    """The normal equations of min |F a + B b - r|^2: F^T F, F^T B, B^T B, F^T r, B^T r."""

    ff: np.ndarray
    fb: np.ndarray
    bb: np.ndarray
    fr: np.ndarray
    br: np.ndarray


def landmark_grams(template: Template, bases):
    """(I^T I, I^T E, E^T E, I^T, E^T) of the landmark rows: the same for every pose (cached)."""
    cache = template.__dict__.setdefault("_landmark_grams", {})
    if len(bases[1]) not in cache:
        ident, expr = bases[1].reshape(len(bases[1]), -1).T, bases[2].reshape(len(bases[2]), -1).T
        cache[len(bases[1])] = (ident.T @ ident, ident.T @ expr, expr.T @ expr, ident.T, expr.T)
    return cache[len(bases[1])]


def solve_coefficients(y_sets, bases, depth: DepthRows | None, template, opts: FitOptions,
                       fixed: np.ndarray | None = None):  # fmt: skip
    """The bounded least squares of the module docstring for a fixed similarity, through its normal
    equations (the landmark rows' grams are cached; only the right-hand sides and the depth rows change).
    ``fixed``: the first set's weights, given (its expression is taken off its targets)."""
    p0, ident, expr = bases
    k, m, j = len(ident), len(expr), len(y_sets)
    if fixed is not None:
        y_sets = [y_sets[0] - np.tensordot(fixed, expr, 1), *y_sets[1:]]
        if depth is not None:
            shift = np.tensordot(fixed, arkit_basis(template)[:, depth.index], 1)
            depth = DepthRows(depth.index, depth.target - shift, depth.weight, depth.direction)
    ii, ie, ee, it, et = landmark_grams(template, bases)
    rs = [(y - p0).ravel() for y in y_sets]
    ff, fb, bb = j * ii, np.tile(ie, (1, j)), np.zeros((m * j, m * j))
    for i in range(j):
        bb[m * i : m * (i + 1), m * i : m * (i + 1)] = ee
    normal = Normal(ff, fb, bb, it @ np.sum(rs, 0), np.concatenate([et @ r for r in rs]))
    if depth is not None and len(depth.index):
        w = np.sqrt(opts.depth_weight * depth.weight)[:, None]
        along = lambda x: np.einsum("kdc,dc->dk", x, depth.direction)  # noqa: E731
        di = w * along(template.identity[:k, depth.index])
        de = w * along(arkit_basis(template)[:, depth.index])
        rd = w[:, 0] * ((depth.target - template.neutral[depth.index]) * depth.direction).sum(1)
        normal.ff[:] += di.T @ di
        normal.fb[:, :m] += di.T @ de  # the depth is the first set's photo, in its expression
        normal.bb[:m, :m] += de.T @ de
        normal.fr[:] += di.T @ rd
        normal.br[:m] += de.T @ rd
    upper, reg = opts.expression_bounds()
    uppers = np.tile(upper, j)
    if fixed is not None:
        uppers[:m] = 0.0  # nothing left for the first set's weights to explain
    alpha, beta = ridge_bounded(normal, opts.identity_reg, np.kron(np.eye(j), reg), uppers)
    beta = beta.reshape(j, m)
    if fixed is not None:
        beta[0] = fixed
    return alpha, beta


def ridge_bounded(normal: Normal, reg_free: float, reg_bounded: np.ndarray, upper: np.ndarray):
    """min |F a + B b - r|^2 + reg_f |a|^2 + b^T reg_b b with 0 <= b <= upper and a free.

    a is eliminated in closed form (a = (F^T F + reg_f)^-1 F^T (r - B b)), which leaves a small
    bounded problem in b alone (its Cholesky form goes to ``lsq_linear``)."""
    from scipy.optimize import lsq_linear

    gram = normal.ff + reg_free * np.eye(len(normal.ff))
    solve = lambda x: np.linalg.solve(gram, x)  # noqa: E731
    fb, fr = normal.fb, normal.fr
    q = normal.bb - fb.T @ solve(fb) + reg_bounded
    g = normal.br - fb.T @ solve(fr)
    free = upper > 0  # a weight bounded to 0 is left out of the bounded problem
    beta = np.zeros(len(upper))
    if free.any():
        q, g = q[np.ix_(free, free)], g[free]
        chol = np.linalg.cholesky(q)  # q = L L^T: |L^T b - L^-1 g|^2 = b^T q b - 2 g^T b + const
        beta[free] = lsq_linear(chol.T, np.linalg.solve(chol, g), bounds=(0.0, upper[free]), method="bvls").x
    return solve(fr - fb @ beta), beta


def posed_landmarks(bases, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
    p0, ident, expr = bases
    return p0 + np.tensordot(alpha, ident, 1) + np.tensordot(beta, expr, 1)


def fit_head(landmark_sets, depth_rows=None, opts: FitOptions | None = None,
             template: Template | None = None, expression: np.ndarray | None = None) -> HeadFit:  # fmt: skip
    """Fit to ``landmark_sets`` ((J, 468, 3) target points; the first is the photo whose expression
    the head shows).  ``depth_rows(pose, shape)`` -> :class:`DepthRows` or None, called each round
    with the current similarity and the posed template-frame vertices.  ``expression``: the first
    photo's 51 weights when known (MediaPipe's blendshapes): the identity is fitted under them."""
    opts, template = opts or FitOptions(), template or load_template()
    targets = [np.asarray(s, np.float64)[:468] for s in landmark_sets]
    bases = landmark_bases(template, opts.num_identity)
    rigid = rigid_landmarks(bases[0])
    alpha, beta = np.zeros(len(bases[1])), np.zeros((len(targets), len(bases[2])))
    fixed = None if expression is None else np.clip(np.asarray(expression, np.float64), 0.0, 1.0)
    if fixed is not None:
        beta[0] = fixed
    for _ in range(opts.iterations):
        posed = posed_landmarks(bases, alpha, beta[0])
        pose = Similarity(*similarity(posed[rigid], targets[0][rigid]))
        depth = None
        if depth_rows is not None:
            face = vertices(template, alpha, beta[0], opts.num_identity, upto=FACE_VERTICES)
            depth = depth_rows(pose, face)
        in_template = [pose.inverse(t) for t in targets]
        alpha, beta = solve_coefficients(in_template, bases, depth, template, opts, fixed)
    residual = posed_landmarks(bases, alpha, beta[0]) - pose.inverse(targets[0])
    return HeadFit(pose, alpha, beta, float(np.sqrt((residual**2).sum(1).mean())))


def vertices(template: Template, alpha: np.ndarray, beta: np.ndarray | None = None,
             num_identity: int | None = None, upto: int | None = None) -> np.ndarray:  # fmt: skip
    """(V, 3) template-frame vertices of identity ``alpha`` (and ARKit weights ``beta``); ``upto``:
    only the first ``upto`` vertices (the face part is vertices 0 to FACE_VERTICES - 1)."""
    k = len(alpha) if num_identity is None else num_identity
    n = template.num_vertices if upto is None else upto
    flat = lambda x: x[:, :n].reshape(len(x), -1)  # noqa: E731
    out = template.neutral[:n] + (alpha[:k].astype(np.float32) @ flat(template.identity[:k])).reshape(n, 3)
    if beta is not None:
        out = out + (beta.astype(np.float32) @ flat(arkit_basis(template))).reshape(n, 3)
    return out

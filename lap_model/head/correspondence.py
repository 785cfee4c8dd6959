"""Points on the template's surface: similarity alignment, closest points, barycentric sampling.

A surface point is a triangle (three vertex indices) and its barycentric weights, so it follows the
mesh through every identity and expression: ``sample(vertices, tri, bary)``.
"""

from __future__ import annotations

import numpy as np


def similarity(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, t) of the least-squares similarity dst ~ s R src + t (Umeyama 1991), rows are points."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    u, sing, vt = np.linalg.svd(b.T @ a / len(src))
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1
    rot = u @ sign @ vt
    scale = float(np.trace(np.diag(sing) @ sign) / (a**2).sum(1).mean())
    return scale, rot, mu_d - scale * rot @ mu_s


def apply_similarity(points: np.ndarray, scale: float, rot: np.ndarray, shift: np.ndarray) -> np.ndarray:
    return scale * np.asarray(points) @ rot.T + shift


def sample(vertices: np.ndarray, tri: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """(..., V, 3) vertices -> (..., P, 3) surface points."""
    return np.einsum("...pkc,pk->...pc", vertices[..., tri, :], bary)


def sampling_matrix(tri: np.ndarray, bary: np.ndarray, num_vertices: int):
    """The sparse (P, V) matrix M with M @ vertices == sample(vertices, tri, bary)."""
    from scipy import sparse

    rows = np.repeat(np.arange(len(tri)), 3)
    return sparse.csr_matrix((bary.ravel(), (rows, tri.ravel())), shape=(len(tri), num_vertices))


def _closest_on_segment(p, a, b):
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-20), 0.0, 1.0)
    return a + t[..., None] * ab


def _closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(P, T, 3) closest points of points p (P, 1, 3) on triangles a, b, c (1, T, 3)."""
    n = np.cross(b - a, c - a)
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-20)
    q = p - ((p - a) * n).sum(-1, keepdims=True) * n  # onto the plane
    bary = barycentric(q, a, b, c)
    inside = (bary >= 0).all(-1, keepdims=True)
    edges = np.stack(
        [_closest_on_segment(q, a, b), _closest_on_segment(q, b, c), _closest_on_segment(q, c, a)]
    )
    nearest = np.take_along_axis(edges, np.linalg.norm(edges - q, axis=-1).argmin(0)[None, ..., None], 0)[0]
    return np.where(inside, q, nearest)


def barycentric(q: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Barycentric weights (..., 3) of points q in triangles (a, b, c) (q in their plane)."""
    v0, v1, v2 = b - a, c - a, q - a
    d00, d01, d11 = (v0 * v0).sum(-1), (v0 * v1).sum(-1), (v1 * v1).sum(-1)
    d20, d21 = (v2 * v0).sum(-1), (v2 * v1).sum(-1)
    den = np.maximum(d00 * d11 - d01 * d01, 1e-30)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return np.stack([1.0 - v - w, v, w], -1)


def closest_points(vertices: np.ndarray, tris: np.ndarray, points: np.ndarray, chunk: int = 16):
    """Each point's closest point on the triangles: (tri (P, 3), bary (P, 3), distance (P,))."""
    a, b, c = (vertices[tris[:, k]][None] for k in range(3))
    out_tri, out_bary, out_dist = [], [], []
    for start in range(0, len(points), chunk):
        p = points[start : start + chunk, None, :]
        q = _closest_on_triangles(p, a, b, c)
        dist = np.linalg.norm(q - p, axis=-1)
        best = dist.argmin(1)
        rows = np.arange(len(best))
        bary = barycentric(q[rows, best], a[0, best], b[0, best], c[0, best])
        out_tri.append(tris[best])
        out_bary.append(np.clip(bary, 0.0, 1.0) / np.clip(bary, 0.0, 1.0).sum(-1, keepdims=True))
        out_dist.append(dist[rows, best])
    return np.concatenate(out_tri), np.concatenate(out_bary), np.concatenate(out_dist)


def fit_modes(shape, modes, tri, bary, target, reg: float) -> np.ndarray:
    """Ridge coefficients c of ``modes`` (K, V, 3) so the surface points of shape + c . modes meet
    ``target`` (P, 3): min |A c - r|^2 + reg |c|^2."""
    basis = sample(modes, tri, bary).reshape(len(modes), -1).T  # (3P, K)
    residual = (target - sample(shape, tri, bary)).ravel()
    lhs = basis.T @ basis + reg * np.eye(len(modes))
    return np.linalg.solve(lhs, basis.T @ residual)

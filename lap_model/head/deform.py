"""The face follows LAP's depth: depth constraints and a Laplacian deformation of the fitted head.

Depth constraints.  A template vertex of the face, posed into the reconstruction's canonical camera,
projects to a pixel of the personalised depth map; the point on its camera ray at that depth is where
the surface is.  Only front-facing vertices inside the face mask count, weighted by their distance
from the mask's rim (so the constraint fades in, no seam), and none that sits implausibly far away.

The deformation.  A displacement field D on the skin minimises

    w_s |L D|^2 + anchor |D|^2 + sum_depth w_i |D_i - d_i|^2 + w_l |M D - m|^2

(L the uniform graph Laplacian, M the landmarks' sampling matrix; every narrow-face vertex has a
depth row, d_i = 0 where LAP has no depth there, so the matrix is the template's alone and is
factored once per process): the bi-Laplacian keeps D smooth
across the face's edge, so the skull, ears and neck follow the identity fit and blend into the face
without a seam.  The eyeballs, teeth and tongue move with the mean displacement of their sockets.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np

from .. import camera
from .correspondence import sampling_matrix
from .fit import DepthRows, Similarity
from .template import MOUTH_PARTS, NARROW_FACE_VERTICES, Template, load_template


@dataclass(frozen=True)
class DepthMap:
    """The reconstruction's personalised canonical depth and where it holds the face."""

    depth: np.ndarray  # (R, R) model units
    mask: np.ndarray  # (R, R) bool
    fov_deg: float
    rim_px: float = 0.0  # feather width in pixels (0: 5 % of R)

    def weight_map(self) -> np.ndarray:
        """(R, R) constraint weight: 0 off the mask, rising to 1 ``rim_px`` inside it."""
        rim = self.rim_px or 0.05 * len(self.depth)
        inside = cv2.distanceTransform(self.mask.astype(np.uint8), cv2.DIST_L2, 3)
        return np.clip(inside / rim, 0.0, 1.0).astype(np.float64)


def vertex_normals(vertices: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """(V, 3) unit area-weighted vertex normals of ``tris`` (zero where no triangle touches)."""
    a, b, c = (vertices[tris[:, k]] for k in range(3))
    face_n = np.cross(b - a, c - a)
    index = tris.ravel()
    weights = np.repeat(face_n, 3, axis=0)
    out = np.stack([np.bincount(index, weights[:, d], minlength=len(vertices)) for d in range(3)], 1)
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-12)


def sample_image(image: np.ndarray, x: np.ndarray, y: np.ndarray, border=cv2.BORDER_CONSTANT) -> np.ndarray:
    """Bilinear samples of ``image`` (H, W[, C]) at pixel coordinates (x, y) (N,); zero outside."""
    n = len(x)
    width = 1024
    rows = max(1, -(-n // width))
    grid = np.zeros((2, rows * width), np.float32)  # cv2.remap wants maps of under 32767 per side
    grid[0, :n], grid[1, :n] = x, y
    maps = grid.reshape(2, rows, width)
    image = np.ascontiguousarray(image, np.float32)
    out = cv2.remap(image, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=border, borderValue=0.0)
    return out.reshape((rows * width,) + out.shape[2:])[:n]


def depth_targets(depth: DepthMap, pose: Similarity, shape: np.ndarray, normals: np.ndarray,
                  index: np.ndarray, max_offset_cm: float = 1.5) -> DepthRows:  # fmt: skip
    """Depth constraints (template frame) for the vertices ``index`` of ``shape`` posed by ``pose``."""
    size = len(depth.depth)
    f, c = camera.focal_length(size, depth.fov_deg), (size - 1) / 2
    points = pose.apply(shape[index])
    n_cam = normals[index] @ pose.rotation.T
    u, v = f * points[:, 0] / points[:, 2] + c, f * points[:, 1] / points[:, 2] + c
    filled = np.where(depth.mask, depth.depth, 0.0)
    weight = sample_image(depth.weight_map(), u, v)
    cover = sample_image(depth.mask.astype(np.float32), u, v)
    d = sample_image(filled, u, v) / np.maximum(cover, 1e-6)
    facing = (n_cam * points).sum(1) / np.linalg.norm(points, axis=1) < -0.2
    target = pose.inverse(points * (d / points[:, 2])[:, None])
    near = np.linalg.norm(target - shape[index], axis=1) < max_offset_cm
    keep = facing & (cover > 0.99) & (weight > 0) & near
    ray = points / np.linalg.norm(points, axis=1, keepdims=True) @ pose.rotation  # into the template frame
    return DepthRows(index[keep], target[keep], weight[keep], ray[keep])


def depth_row_maker(depth: DepthMap, template: Template, stride: int = 3):
    """``depth_rows(pose, shape)`` for :func:`.fit.fit_head`: every ``stride``-th narrow-face vertex."""
    index = np.arange(0, NARROW_FACE_VERTICES, stride)
    tris = template.triangles(("face",))

    def depth_rows(pose: Similarity, shape: np.ndarray) -> DepthRows:
        return depth_targets(depth, pose, shape, vertex_normals(shape, tris), index)

    return depth_rows


def uniform_laplacian(edges: np.ndarray, num: int):
    """(num, num) sparse graph Laplacian I - D^-1 A on the edges among vertices < num."""
    from scipy import sparse

    edges = edges[(edges < num).all(1)]
    rows, cols = np.concatenate([edges[:, 0], edges[:, 1]]), np.concatenate([edges[:, 1], edges[:, 0]])
    adj = sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(num, num))
    deg = np.asarray(adj.sum(1)).ravel()
    return sparse.identity(num, format="csr") - sparse.diags(1.0 / np.maximum(deg, 1)) @ adj


@dataclass(frozen=True)
class DeformOptions:
    smooth: float = 10.0
    anchor: float = 1e-3
    landmark_weight: float = 1.0
    depth_weight: float = 1.0


@cache
def laplacian_factor(opts: DeformOptions):
    """The system matrix of the template's skin, factored once: every narrow-face vertex carries a
    depth row, so the matrix does not depend on the person (only the right-hand side does)."""
    from scipy import sparse
    from scipy.sparse.linalg import splu

    template = load_template()
    skin = len(template.skin)  # the skin is vertices 0..skin-1, the eyeballs follow
    lap = uniform_laplacian(template.edges, skin)
    m = sampling_matrix(template.mediapipe_triangles, template.mediapipe_barycentric, skin)
    diag = np.full(skin, opts.anchor)
    diag[:NARROW_FACE_VERTICES] += opts.depth_weight
    system = opts.smooth * (lap.T @ lap) + opts.landmark_weight * (m.T @ m) + sparse.diags(diag)
    return splu(system.tocsc()), m


def residual_field(template: Template, posed: np.ndarray, landmarks: np.ndarray, depth: DepthRows | None,
                   opts: DeformOptions | None = None) -> np.ndarray:  # fmt: skip
    """(V, 3) the displacement D of the module docstring (template frame): ``posed`` (V, 3) the fitted
    head in the photo's expression, ``landmarks`` (468, 3) the target landmarks in the template frame.

    A narrow-face vertex without a depth row keeps the identity fit (its target displacement is 0);
    a feathered one's target is its weight times the way to the depth."""
    opts = opts or DeformOptions()
    lu, m = laplacian_factor(opts)
    skin = lu.shape[0]
    rhs = opts.landmark_weight * (m.T @ (landmarks - m @ posed[:skin]))
    if depth is not None and len(depth.index):
        along = ((depth.target - posed[depth.index]) * depth.direction).sum(1, keepdims=True)
        offset = depth.weight[:, None] * along * depth.direction  # the depth is known, not the slide
        rhs[depth.index] += opts.depth_weight * offset
    field = lu.solve(np.ascontiguousarray(rhs))
    out = np.zeros_like(posed)
    out[:skin] = field
    followers = (("eye_socket_l", ("sclera_l", "iris_l")), ("eye_socket_r", ("sclera_r", "iris_r")),
                 ("mouth_socket", MOUTH_PARTS))  # fmt: skip
    for socket, parts in followers:  # eyeballs, teeth and tongue move with their socket
        out[template.part_mask(parts)] = field[template.part_mask((socket,))[:skin]].mean(0)
    return out

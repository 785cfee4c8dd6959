"""The landmark prior: MediaPipe's 3D landmarks of each photo -> a canonical depth, a mask and a pose.

LAP learns the whole face from photos; here it stands on a real-photo-trained shape prior instead
(issue 9): MediaPipe FaceMesh's 468 landmarks, with their relative depth, of every photo.

Coordinates.  A landmark set is (468, 3) in a photo's pixels: (u, v) pixel centres and w the depth
on the same pixel scale (MediaPipe's z times the image width; smaller = nearer).  The *canonical*
landmarks are the same points in the canonical frame at size S (64): the frontal view in which the
training framing rule holds (``lap_model.camera.FRAMING_*``): the oval 234..454 spans 0.75 of S - 1
and the eye midpoint sits at 0.40 of S - 1 from the top, centred (the mean face is framed by
exactly this rule, so :func:`frame_landmarks` reproduces it by aligning onto the mean face).

Per photo: a rotation R (Umeyama, onto the reference mesh), a scale from the oval width, and the
photo point ``centre`` where the canonical frame's rotation centre lands.  Then
``canonical = R^T (L - centre) / scale + c0`` with c0 = ((S-1)/2, (S-1)/2, 0), and ``view`` is the
model's raw viewpoint (Euler angles of R and the translation of ``centre``).  Canonical depth of a
pixel-unit w is ``rot_center_depth + w / f`` with f the focal length at S.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np
import torch

from . import camera
from . import face_mesh as lm
from .config import RendererConfig
from .face_mesh import load_canonical_mesh
from .raster import rasterize

PRIOR_SIZE = 64
EXTEND_FALLOFF_PX = 10.0  # beyond the landmark mesh the prior bends back to the border depth over this
EYES = list(lm.RIGHT_EYE) + list(lm.LEFT_EYE)


@dataclass(frozen=True)
class Alignment:
    """How one photo's landmarks sit relative to the canonical frame."""

    rotation: np.ndarray  # (3, 3) canonical -> photo, camera axes (x right, y down, z away)
    scale: float  # photo pixels per canonical pixel
    centre: np.ndarray  # (3,) photo pixel-3D point of the canonical rotation centre c0


@dataclass(frozen=True)
class PhotoPrior:
    """The prior of one photo (arrays at S = 64, canonical frame unless said)."""

    found: bool  # False: MediaPipe found no face; the mean face stands in (flagged)
    landmarks: np.ndarray  # (468, 3) canonical landmarks (pixel-3D at S)
    view: np.ndarray  # (6,) raw viewpoint in the model's tanh units (pitch, yaw, roll, tx, ty, tz)
    depth: np.ndarray  # (S, S) float32, the canonical prior depth, extended to the full grid
    mask: np.ndarray  # (S, S) bool, the landmark mesh's pixels


@dataclass(frozen=True)
class SetPrior:
    """The priors of a photo set, ready for the model (numpy, S = 64)."""

    photo_depth: np.ndarray  # (N, S, S) float32, each photo's canonical prior depth (extended)
    photo_mask: np.ndarray  # (N, S, S) bool, the landmark mesh's pixels of each photo
    depth: np.ndarray  # (S, S) float32, the aggregated (robust median) prior depth, extended
    mask: np.ndarray  # (S, S) bool
    view: np.ndarray  # (N, 6) float32, raw landmark viewpoints
    found: np.ndarray  # (N,) bool


# ---------------------------------------------------------------------------------------------
# The reference: MediaPipe's canonical mesh in the canonical frame


@cache
def reference_landmarks(size: int = PRIOR_SIZE) -> np.ndarray:
    """(468, 3) the canonical mesh framed by the training rule, in pixel-3D at ``size``."""
    vertices = load_canonical_mesh()["vertices"].astype(np.float64)
    scale, offset = camera.frame_identity(vertices)
    cam = offset + scale * vertices * np.array([1.0, -1.0, -1.0])  # template -> camera axes
    f, c = camera.focal_length(size, RendererConfig().fov_deg), (size - 1) / 2
    return np.stack([cam[:, 0] / cam[:, 2] * f + c, cam[:, 1] / cam[:, 2] * f + c, (cam[:, 2] - 1) * f], 1)


@cache
def mesh_triangles() -> np.ndarray:
    return load_canonical_mesh()["triangles"].astype(np.int64)


# ---------------------------------------------------------------------------------------------
# Alignment


def umeyama_rotation(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The rotation R (3, 3) of the least-squares similarity dst ~ s R src + t (Umeyama 1991)."""
    a, b = src - src.mean(0), dst - dst.mean(0)
    u, _, vt = np.linalg.svd(b.T @ a)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1
    return u @ sign @ vt


@cache
def rigid_landmarks() -> np.ndarray:
    """Indices of the landmarks that expressions barely move: the face above the nose base (the
    mouth, jaw and chin would tilt the pose when the jaw opens)."""
    ref = reference_landmarks()
    return np.flatnonzero(ref[:, 1] < ref[lm.NOSE_BASE, 1])


def frame_landmarks(points: np.ndarray, size: int = PRIOR_SIZE) -> Alignment:
    """The framing rule on a photo's (>= 468, 3) landmarks: oval width -> scale, eyes -> centre; the
    rotation from the rigid (upper-face) landmarks."""
    ref = reference_landmarks(size)
    points = np.asarray(points, np.float64)[: lm.NUM_VERTICES]
    rigid = rigid_landmarks()
    rotation = umeyama_rotation(ref[rigid], points[rigid])
    oval = np.linalg.norm(points[lm.LEFT_CHEEK_EDGE] - points[lm.RIGHT_CHEEK_EDGE])
    ref_oval = np.linalg.norm(ref[lm.LEFT_CHEEK_EDGE] - ref[lm.RIGHT_CHEEK_EDGE])
    scale = float(oval / ref_oval)
    c0 = np.array([(size - 1) / 2, (size - 1) / 2, 0.0])
    centre = points[EYES].mean(0) + scale * rotation @ (c0 - ref[EYES].mean(0))
    return Alignment(rotation, scale, centre)


def to_canonical(points: np.ndarray, alignment: Alignment, size: int = PRIOR_SIZE) -> np.ndarray:
    """(468, 3) photo landmarks -> canonical landmarks (pixel-3D at ``size``)."""
    c0 = np.array([(size - 1) / 2, (size - 1) / 2, 0.0])
    moved = (np.asarray(points, np.float64)[: lm.NUM_VERTICES] - alignment.centre) / alignment.scale
    return moved @ alignment.rotation + c0  # row vectors times R = R^T applied


def rotation_to_euler_deg(rotation: np.ndarray) -> np.ndarray:
    """(pitch, yaw, roll) in degrees of R = Rz(roll) Ry(yaw) Rx(pitch) (the renderer's convention)."""
    yaw = -math.asin(float(np.clip(rotation[2, 0], -1.0, 1.0)))
    pitch = math.atan2(rotation[2, 1], rotation[2, 2])
    roll = math.atan2(rotation[1, 0], rotation[0, 0])
    return np.degrees([pitch, yaw, roll])


def view_from_alignment(alignment: Alignment, photo_size: int, cfg: RendererConfig) -> np.ndarray:
    """(6,) the model's raw viewpoint (tanh units) that this alignment implies for a photo of that size.

    The translation moves the rotation centre to where the photo shows it, at rot_center_depth.
    """
    angles = rotation_to_euler_deg(alignment.rotation) / cfg.xyz_rotation_range_deg
    f, c = camera.focal_length(photo_size, cfg.fov_deg), (photo_size - 1) / 2
    shift = (alignment.centre[:2] - c) / f * cfg.rot_center_depth
    xy = shift / cfg.xy_translation_range if cfg.xy_translation_range > 0 else np.zeros(2)
    return np.clip(np.concatenate([angles, xy, [0.0]]), -1.0, 1.0).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Canonical depth from canonical landmarks


def rasterize_landmarks(
    canonical: np.ndarray, cfg: RendererConfig, size: int = PRIOR_SIZE
) -> tuple[np.ndarray, np.ndarray]:
    """Z-buffer the canonical landmark mesh: (depth (S, S) float32 model units, NaN off it; mask)."""
    f = camera.focal_length(size, cfg.fov_deg)
    depth = cfg.rot_center_depth + canonical[:, 2] / f
    frags = rasterize(canonical[:, :2] * (size / PRIOR_SIZE) if size != PRIOR_SIZE else canonical[:, :2],
                      depth, mesh_triangles(), size, cull=0)  # fmt: skip
    out = np.where(frags.covered, frags.depth, np.nan).astype(np.float32)
    return out, frags.covered


def _normalised_fill(depth: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Fill outside ``mask`` by mask-normalised Gaussian blurs, finest scale that reaches first."""
    filled = np.where(mask, depth, 0.0).astype(np.float32)
    weight = mask.astype(np.float32)
    out = filled.copy()
    todo = ~mask
    for sigma in (1.5, 3.0, 6.0, 12.0, 24.0):
        num = cv2.GaussianBlur(filled, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
        den = cv2.GaussianBlur(weight, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
        reach = todo & (den > 0.05)
        out[reach] = num[reach] / den[reach]
        todo &= ~reach
    out[todo] = np.median(depth[mask]) if mask.any() else 1.0
    return out


def extend_prior(depth: np.ndarray, mask: np.ndarray, cfg: RendererConfig) -> np.ndarray:
    """A smooth full-grid depth: the mesh where it is, continued outward and bent back to the border.

    Continuation keeps the rim's depth and slope soft (no cliff reaches the network); the smoothstep
    toward ``border_depth`` over ``EXTEND_FALLOFF_PX`` makes the forehead and temples recede.
    """
    if not mask.any():
        return np.full(depth.shape, cfg.border_depth, np.float32)
    filled = _normalised_fill(depth, mask)
    dist = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 3)
    t = np.clip(dist / EXTEND_FALLOFF_PX, 0.0, 1.0)
    bend = t * t * (3 - 2 * t)
    target = np.maximum(filled, cfg.border_depth)
    out = filled + (target - filled) * bend
    out = np.where(mask, depth, out)
    smooth = cv2.GaussianBlur(out, (0, 0), 1.0, borderType=cv2.BORDER_REPLICATE)
    return np.where(mask, out, smooth).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Per photo and per set


def photo_prior(points: np.ndarray | None, photo_size: int, cfg: RendererConfig) -> PhotoPrior:
    """The prior of one photo from its landmarks in its own pixels (None: the mean face, flagged).

    ``photo_size`` is the side of the (square) photo the landmarks are in: the view's translation is
    relative to its centre.  A crop made by :func:`lap_model.faces.crop_box_from_landmarks` has the
    rotation centre at its centre, so its view has no translation.
    """
    if points is None:
        return mean_face(cfg)
    points = np.asarray(points, np.float64)[: lm.NUM_VERTICES] * (PRIOR_SIZE / photo_size)
    alignment = frame_landmarks(points)
    canonical = to_canonical(points, alignment)
    depth, mask = rasterize_landmarks(canonical, cfg)
    view = view_from_alignment(alignment, PRIOR_SIZE, cfg)
    return PhotoPrior(True, canonical, view, extend_prior(depth, mask, cfg), mask)


@cache
def mean_face(cfg: RendererConfig) -> PhotoPrior:
    """MediaPipe's canonical (mean) face, frontal, flagged not found: rasterised once per config, as
    every faceless photo and every prior-less forward pass asks for it."""
    canonical = reference_landmarks()
    depth, mask = rasterize_landmarks(canonical, cfg)
    return PhotoPrior(False, canonical, np.zeros(6, np.float32), extend_prior(depth, mask, cfg), mask)


def aggregate_landmarks(canonical: np.ndarray, found: np.ndarray) -> np.ndarray:
    """(N, 468, 3) canonical landmarks -> (468, 3): the per-vertex median of the photos that found a face.

    The median shrugs off one photo's expression or a landmark guessed on a turned-away side.
    """
    use = canonical[found] if found.any() else canonical
    return np.median(use, axis=0)


def prior_tensors(sets: list[SetPrior], device="cpu"):
    """Batch several :class:`SetPrior` (sets of any sizes, padded) into :class:`PriorInputs`."""
    b, n = len(sets), max(len(s.view) for s in sets)
    photo_depth = np.repeat(np.stack([s.depth for s in sets])[:, None], n, axis=1)
    photo_mask = np.zeros((b, n, PRIOR_SIZE, PRIOR_SIZE), np.float32)
    view = np.zeros((b, n, 6), np.float32)
    for i, s in enumerate(sets):
        k = len(s.view)
        photo_depth[i, :k], photo_mask[i, :k], view[i, :k] = s.photo_depth, s.photo_mask, s.view
    depth = np.stack([s.depth for s in sets])
    as_t = lambda a: torch.from_numpy(np.ascontiguousarray(a, np.float32)).to(device)  # noqa: E731
    return PriorInputs(as_t(photo_depth), as_t(photo_mask), as_t(depth), as_t(view))


def inputs_for(landmarks: list, photo_size: int, cfg: RendererConfig, device="cpu") -> PriorInputs:
    """One set's :class:`PriorInputs` from its photos' landmarks (each (>= 468, 3) in the photo's
    pixels, or None for the mean face), photos of side ``photo_size``."""
    return prior_tensors([set_prior([photo_prior(p, photo_size, cfg) for p in landmarks], cfg)], device)


def set_prior(priors: list[PhotoPrior], cfg: RendererConfig) -> SetPrior:
    """Stack the photos' priors and rasterise the aggregated one (extended to the full grid)."""
    found = np.array([p.found for p in priors])
    if len(priors) == 1:
        depth, mask = priors[0].depth, priors[0].mask
    else:
        median = aggregate_landmarks(np.stack([p.landmarks for p in priors]), found)
        d, mask = rasterize_landmarks(median, cfg)
        depth = extend_prior(d, mask, cfg)
    return SetPrior(
        photo_depth=np.stack([p.depth for p in priors]),
        photo_mask=np.stack([p.mask for p in priors]),
        depth=depth,
        mask=mask,
        view=np.stack([p.view for p in priors]).astype(np.float32),
        found=found,
    )


# ---------------------------------------------------------------------------------------------
# As tensors, for the model


@dataclass
class PriorInputs:
    """The landmark prior of a batch of photo sets (see :mod:`lap_model.prior`), as tensors.

    photo_depth (B, N, S, S) each photo's canonical prior depth (model units, full grid);
    photo_mask (B, N, S, S) float, the landmark mesh's pixels; depth (B, S, S) the aggregated prior;
    view (B, N, 6) the landmark viewpoints in the view net's raw (tanh) units.
    """

    photo_depth: torch.Tensor
    photo_mask: torch.Tensor
    depth: torch.Tensor
    view: torch.Tensor

    def to(self, device) -> PriorInputs:
        tensors = (self.photo_depth, self.photo_mask, self.depth, self.view)
        return PriorInputs(*(t.to(device) for t in tensors))


def mean_face_prior(b: int, n: int, like: torch.Tensor, cfg: RendererConfig) -> PriorInputs:
    """The prior of photos in which no face was found: MediaPipe's canonical (mean) face, frontal."""
    single = mean_face(cfg)
    depth = torch.from_numpy(single.depth).to(like)
    mask = torch.from_numpy(single.mask.astype("float32")).to(like)
    return PriorInputs(
        depth.expand(b, n, *depth.shape).clone(),
        mask.expand(b, n, *mask.shape).clone(),
        depth.expand(b, *depth.shape).clone(),
        like.new_zeros(b, n, 6),
    )


PIXEL_RESIDUAL_INPUTS = 7  # unwrapped photo (3), its visibility, its own and the set's prior depth, the mask


def pixel_residual_inputs(photos: torch.Tensor, prior: PriorInputs, views: torch.Tensor,
                          cfg: RendererConfig) -> torch.Tensor:  # fmt: skip
    """(B, N, PIXEL_RESIDUAL_INPUTS, S, S), the input of the model's pixel-aligned residual: each photo
    (B, N, 3, S, S) unwrapped into the canonical frame through its own prior depth and its raw view
    (B, N, 6) (detached: the unwrapping is an input, not a path for gradients), its visibility, its
    own and the set's prior depth (normalised) and the prior's mask."""
    from .renderer import unwrap_photo
    from .renderer.camera import normalise_depth

    b, n, _, s, _ = photos.shape
    with torch.no_grad():
        unwrapped, visible = unwrap_photo(photos.flatten(0, 1), prior.photo_depth.flatten(0, 1),
                                          views.detach().flatten(0, 1), cfg)  # fmt: skip
    own = normalise_depth(prior.photo_depth, cfg).clamp(-2, 2)
    aggregated = normalise_depth(prior.depth, cfg).clamp(-2, 2)[:, None].expand(b, n, s, s)
    maps = [visible.view(b, n, s, s) * 2 - 1, own, aggregated, prior.photo_mask * 2 - 1]
    return torch.cat([unwrapped.view(b, n, 3, s, s), torch.stack(maps, dim=2)], dim=2)

"""The features drawn onto a synthetic identity's skin atlas (:mod:`texture`): brows, eyelashes, the
hair and its hairline, stubble and beards, freckles and moles, and the masks and spots they are drawn
with.  Sizes are in atlas pixels; regions such as the hairline or a beard are defined on the texels'
template-space points.
"""

from __future__ import annotations

import cv2
import numpy as np

from .. import face_mesh as lm
from .appearance import Appearance
from .noise import fractal_noise, smoothstep, value_noise


def polygon_mask(size: int, points_px: np.ndarray, blur: float = 0.0) -> np.ndarray:
    canvas = np.zeros((size, size), np.uint8)
    cv2.fillPoly(canvas, [np.round(points_px * 4).astype(np.int32)], 255, lineType=cv2.LINE_AA, shift=2)
    mask = canvas.astype(np.float32) / 255
    if blur > 0:
        mask = cv2.GaussianBlur(mask, (0, 0), blur)
    return mask


def gauss_at(size: int, centre_px, sigma_px: float) -> np.ndarray:
    """A round Gaussian spot, built as the outer product of two 1-D Gaussians (cheap)."""
    axis = np.arange(size, dtype=np.float32)
    gx = np.exp(-((axis - centre_px[0]) ** 2) / (2 * sigma_px**2))
    gy = np.exp(-((axis - centre_px[1]) ** 2) / (2 * sigma_px**2))
    return gy[:, None] * gx[None, :]


def eye_bottom(lmuv: np.ndarray, loop_ids) -> np.ndarray:
    pts = lmuv[list(loop_ids)]
    return np.array([pts[:, 0].mean(), pts[:, 1].max() + 3.0])


def eyelash_lines(size: int, lmuv: np.ndarray, texel: float) -> np.ndarray:
    canvas = np.zeros((size, size), np.uint8)
    for upper in (lm.RIGHT_EYE_UPPER, lm.LEFT_EYE_UPPER):
        pts = np.round(lmuv[list(upper)] * 4).astype(np.int32)
        cv2.polylines(canvas, [pts], False, 255, max(1, int(round(1.5 * texel))), cv2.LINE_AA, shift=2)
    return cv2.GaussianBlur(canvas.astype(np.float32) / 255, (0, 0), 0.6 * texel)


def brow_density(size: int, lmuv: np.ndarray, rng: np.random.Generator, texel: float):
    """Brow density (0..1) and the brow label mask: polygons between the upper and lower brow lines."""
    thickness = rng.uniform(0.7, 1.2)
    density = rng.uniform(0.65, 0.95)
    total = np.zeros((size, size), np.float32)
    for upper, lower in (
        (lm.RIGHT_BROW_UPPER, lm.RIGHT_BROW_LOWER),
        (lm.LEFT_BROW_UPPER, lm.LEFT_BROW_LOWER),
    ):
        up, low = lmuv[list(upper)], lmuv[list(lower)]
        mid = (up + low) / 2
        up, low = mid + (up - mid) * thickness, mid + (low - mid) * thickness
        # Thinner toward the temple end (the first point of each line).
        taper = np.linspace(0.55, 1.0, len(up))[:, None]
        up, low = mid + (up - mid) * taper, mid + (low - mid) * taper
        total = np.maximum(total, polygon_mask(size, np.concatenate([up, low[::-1]]), blur=0.7 * texel))
    hairs = 0.75 + 0.25 * value_noise(rng, size, size // 4)
    return np.clip(total * density * hairs, 0, 1), total > 0.5


def hair_coverage(p: np.ndarray, app: Appearance, edge_noise: np.ndarray | float = 0.0) -> np.ndarray:
    """Where the scalp carries hair (0..1) at template points ``p`` (..., 3).

    Above a hairline that runs from ``app.hairline_y`` on the forehead over the temples (just above
    the ears) to the nape; long hair also covers the sides of the head down past the jaw.
    """
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    azimuth = np.abs(np.arctan2(x, z + 4.5))  # 0 = front, pi = back
    front_line = app.hairline_y + 0.6 * (np.abs(x) / 4.0) ** 2  # recedes a little at the temples
    side_line = 1.5 if not app.long_hair else -12.0
    back_line = -7.0 if not app.long_hair else -16.0
    to_side = smoothstep((azimuth - 0.9) / 0.5)
    to_back = smoothstep((azimuth - 1.8) / 0.6)
    line = front_line * (1 - to_side) + side_line * to_side
    line = line * (1 - to_back) + back_line * to_back
    mask = smoothstep((y - (line + edge_noise)) / 0.6 + 0.5)
    if app.bald:
        mask = mask * smoothstep((azimuth - 1.2) / 0.4) * smoothstep((6.0 - y) / 2.0)
    return mask


def hair_mask(p: np.ndarray, app: Appearance, rng: np.random.Generator, size: int) -> np.ndarray:
    return hair_coverage(p, app, 0.5 * fractal_noise(rng, size, 16, 2)).astype(np.float32)


def with_beard(skin, rng, p, app: Appearance, size: int, on_head: np.ndarray):
    """Stubble or a beard: moustache, chin and jaw, thinning up the cheeks toward the ears."""
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    moustache = np.exp(-0.5 * ((x / 2.3) ** 2 + ((y + 3.2) / 0.55) ** 2)) * (z > 2.0)
    chin = smoothstep((-4.0 - y) / 1.6) * smoothstep((7.4 - np.abs(x)) / 1.2)
    jaw_height = -4.0 + 4.5 * smoothstep((np.abs(x) - 3.5) / 3.5)  # the beard line rises to the ears
    jaw = smoothstep((jaw_height - y) / 1.5) * smoothstep((np.abs(x) - 2.5) / 2.0) * 0.8
    region = np.maximum(np.maximum(moustache, chin), jaw) * smoothstep((z + 3.5) / 2.0)
    region *= on_head * smoothstep((y + 11.0) / 1.5)
    grain = 0.8 + 0.2 * value_noise(rng, size, size // 6)
    amount = (app.beard * region * grain)[..., None]
    stubble = app.hair * 0.6 + skin * 0.25
    return skin * (1 - 0.85 * amount) + 0.85 * amount * stubble


def with_freckles(skin, rng, lmuv, size, app: Appearance):
    """Small brown spots over the nose and cheeks."""
    dots = np.zeros((size, size), np.float32)
    centre = lmuv[4]
    for _ in range(rng.integers(20, 60)):
        at = centre + rng.normal(0, size * 0.06, 2) * np.array([1.4, 0.7])
        radius = max(1, int(round(rng.uniform(0.5, 1.3) * size / 256)))
        cv2.circle(dots, (int(at[0]), int(at[1])), radius, 1.0, -1, cv2.LINE_AA)
    spots = 0.3 * cv2.GaussianBlur(dots, (0, 0), 0.6 * size / 256)[..., None]
    return skin * (1 - spots) + spots * app.skin * np.array([0.75, 0.55, 0.4], np.float32)


def with_moles(skin, rng, lmuv, size):
    face = lmuv[list(lm.FACE_OVAL)]
    lo, hi = face.min(axis=0), face.max(axis=0)
    for _ in range(rng.integers(0, 3)):
        at = rng.uniform(lo + 0.15 * (hi - lo), hi - 0.15 * (hi - lo))
        spot = gauss_at(size, at, rng.uniform(0.7, 1.4) * size / 256)
        skin = skin * (1 - 0.6 * spot[..., None])
    return skin

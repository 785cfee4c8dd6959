"""Everything in a synthetic photo that is not the head: background, occluders, camera noise."""

from __future__ import annotations

import cv2
import numpy as np

from .noise import fractal_noise, value_noise

BACKGROUND_KINDS = ("flat", "gradient", "noise", "shapes", "stripes")


def background(rng: np.random.Generator, size: int) -> np.ndarray:
    """A random (size, size, 3) float32 background: flat, gradient, noise, clutter or stripes."""
    kind = BACKGROUND_KINDS[rng.integers(len(BACKGROUND_KINDS))]
    base = rng.uniform(0.05, 0.95, 3)
    if kind == "flat":
        img = np.broadcast_to(base, (size, size, 3)).copy()
    elif kind == "gradient":
        other = rng.uniform(0.05, 0.95, 3)
        angle = rng.uniform(0, 2 * np.pi)
        ys, xs = np.mgrid[0:size, 0:size] / max(size - 1, 1)
        t = np.clip((np.cos(angle) * (xs - 0.5) + np.sin(angle) * (ys - 0.5)) + 0.5, 0, 1)[..., None]
        img = base * (1 - t) + other * t
    elif kind == "noise":
        other = rng.uniform(0.05, 0.95, 3)
        t = (fractal_noise(rng, size, int(rng.integers(2, 8)), 3)[..., None] + 1) / 2
        img = base * (1 - t) + other * t
    elif kind == "shapes":
        img = _clutter(rng, size, base)
    else:
        img = _stripes(rng, size, base)
    if rng.random() < 0.5:  # out of focus, as backgrounds behind a portrait usually are
        img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), rng.uniform(0.5, 2.5) * size / 64)
    return np.clip(img, 0, 1).astype(np.float32)


def _clutter(rng, size, base):
    img = np.broadcast_to(base, (size, size, 3)).copy().astype(np.float32)
    for _ in range(rng.integers(3, 10)):
        colour = tuple(float(c) for c in rng.uniform(0, 1, 3))
        x, y = rng.integers(0, size, 2)
        r = int(rng.integers(size // 12, size // 3))
        if rng.random() < 0.5:
            cv2.circle(img, (int(x), int(y)), r, colour, -1, cv2.LINE_AA)
        else:
            cv2.rectangle(img, (int(x - r), int(y - r)), (int(x + r), int(y + r // 2)), colour, -1)
    return img


def _stripes(rng, size, base):
    other = rng.uniform(0.05, 0.95, 3)
    angle = rng.uniform(0, np.pi)
    period = rng.uniform(0.05, 0.3) * size
    ys, xs = np.mgrid[0:size, 0:size]
    phase = (np.cos(angle) * xs + np.sin(angle) * ys) / period
    t = (np.sin(2 * np.pi * phase) > 0).astype(np.float32)[..., None]
    return base * (1 - t) + other * t


# ---------------------------------------------------------------------------------------------
# Occluders: drawn over the rendered photo; ``alpha`` says where they hide what is behind.


def occluders(
    rng: np.random.Generator, size: int, difficulty: float, eyes_px: np.ndarray, skin: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(colour (size, size, 3), alpha (size, size)) of the occluders of one photo (often none).

    ``eyes_px``: (2, 2) pixel positions of the subject's right and left eye, for glasses.
    ``skin``: the identity's skin colour, for hands.
    """
    colour = np.zeros((size, size, 3), np.float32)
    alpha = np.zeros((size, size), np.float32)
    chance = 0.45 * difficulty
    if rng.random() < chance * 0.5:
        _glasses(rng, size, eyes_px, colour, alpha)
    if rng.random() < chance * 0.5:
        _hand(rng, size, skin, colour, alpha)
    if rng.random() < chance * 0.6:
        _object(rng, size, colour, alpha)
    return colour, alpha


def _paint(colour, alpha, layer_mask: np.ndarray, layer_colour: np.ndarray, opacity: float = 1.0):
    a = layer_mask * opacity
    colour *= (1 - a)[..., None]
    colour += a[..., None] * layer_colour
    np.maximum(alpha, a, out=alpha)


def _glasses(rng, size, eyes_px, colour, alpha):
    mask = np.zeros((size, size), np.float32)
    eye_dist = float(np.linalg.norm(eyes_px[1] - eyes_px[0]))
    if eye_dist < 2:
        return
    radius = (int(round(eye_dist * rng.uniform(0.35, 0.45))), int(round(eye_dist * rng.uniform(0.25, 0.33))))
    angle = float(np.degrees(np.arctan2(*(eyes_px[1] - eyes_px[0])[::-1])))
    sunglasses = rng.random() < 0.4
    thickness = -1 if sunglasses else max(1, int(round(size / 64 * rng.uniform(0.8, 1.6))))
    for eye in eyes_px:
        cv2.ellipse(
            mask, tuple(int(v) for v in np.round(eye)), radius, angle, 0, 360, 1.0, thickness, cv2.LINE_AA
        )
    bridge = [tuple(int(v) for v in np.round(p)) for p in (eyes_px[0], eyes_px[1])]
    cv2.line(mask, bridge[0], bridge[1], 1.0, max(1, size // 64), cv2.LINE_AA)
    frame = rng.uniform(0.0, 0.25, 3) if rng.random() < 0.7 else rng.uniform(0, 1, 3)
    _paint(colour, alpha, mask, frame, opacity=0.92 if sunglasses else 1.0)


def _hand(rng, size, skin, colour, alpha):
    """A hand-like blob (palm and fingers) reaching in from the bottom or a side."""
    mask = np.zeros((size, size), np.float32)
    side = rng.integers(3)  # 0 bottom, 1 left, 2 right
    reach = rng.uniform(0.25, 0.5) * size
    along = rng.uniform(0.2, 0.8) * size
    if side == 0:
        palm, direction = np.array([along, size - reach * 0.4]), np.array([0.0, -1.0])
    elif side == 1:
        palm, direction = np.array([reach * 0.4, along]), np.array([1.0, 0.0])
    else:
        palm, direction = np.array([size - reach * 0.4, along]), np.array([-1.0, 0.0])
    direction = _rotate(direction, rng.uniform(-0.5, 0.5))
    width = size * rng.uniform(0.16, 0.24)
    cv2.ellipse(
        mask, tuple(int(v) for v in palm), (int(width * 0.6), int(width * 0.75)),
        float(np.degrees(np.arctan2(direction[1], direction[0]))), 0, 360, 1.0, -1, cv2.LINE_AA,
    )  # fmt: skip
    normal = np.array([-direction[1], direction[0]])
    for k in range(4):
        base = palm + direction * width * 0.5 + normal * width * (k - 1.5) * 0.3
        tip = base + _rotate(direction, rng.uniform(-0.2, 0.2)) * width * rng.uniform(0.6, 0.95)
        cv2.line(mask, tuple(int(v) for v in base), tuple(int(v) for v in tip), 1.0,
                 max(1, int(width * 0.22)), cv2.LINE_AA)  # fmt: skip
    shade = 0.6 + 0.4 * (value_noise(rng, size, 3) + 1) / 2
    hand_colour = skin[None, None, :] * shade[..., None] * rng.uniform(0.8, 1.1)
    a = mask
    colour *= (1 - a)[..., None]
    colour += a[..., None] * hand_colour
    np.maximum(alpha, a, out=alpha)


def _object(rng, size, colour, alpha):
    """A rectangle or disc (a microphone, a cup, a sign) coming in from an edge."""
    mask = np.zeros((size, size), np.float32)
    w, h = rng.uniform(0.12, 0.4, 2) * size
    cx = rng.choice([rng.uniform(0, 0.15), rng.uniform(0.85, 1.0), rng.uniform(0.2, 0.8)]) * size
    cy = rng.uniform(0.55, 1.0) * size
    if rng.random() < 0.6:
        rect = ((float(cx), float(cy)), (float(w), float(h)), float(rng.uniform(-30, 30)))
        cv2.fillPoly(mask, [np.round(cv2.boxPoints(rect)).astype(np.int32)], 1.0, cv2.LINE_AA)
    else:
        cv2.circle(mask, (int(cx), int(cy)), int(w / 2), 1.0, -1, cv2.LINE_AA)
    tint = rng.uniform(0, 1, 3)
    pattern = 0.8 + 0.2 * value_noise(rng, size, 4)
    _paint(colour, alpha, mask, tint[None, None, :] * pattern[..., None])


def _rotate(v: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


# ---------------------------------------------------------------------------------------------
# Camera


def camera_effects(image: np.ndarray, rng: np.random.Generator, difficulty: float) -> np.ndarray:
    """Sensor noise and, sometimes, a little defocus blur."""
    size = image.shape[0]
    if rng.random() < 0.3 + 0.3 * difficulty:
        image = cv2.GaussianBlur(image, (0, 0), rng.uniform(0.3, 0.5 + 0.5 * difficulty) * size / 64)
    sigma = rng.uniform(0.002, 0.01 + 0.015 * difficulty)
    image = image + rng.normal(0, sigma, image.shape).astype(np.float32)
    return np.clip(image, 0, 1).astype(np.float32)

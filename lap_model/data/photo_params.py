"""One synthetic photo's pose, light and expression (:class:`PhotoParams`), drawn from its own generators.

The uniform draws come first and ``difficulty`` (0..1) scales them, so that a harder photo of the same
seed widens the same pose and light rather than drawing another (:mod:`synthetic`'s determinism).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..camera import tan_half_fov
from .deform import NEUTRAL, Expression
from .render import Lighting


@dataclass(frozen=True)
class PhotoParams:
    rotation_deg: np.ndarray  # (3,) pitch, yaw, roll
    translation: np.ndarray  # (3,)
    light: Lighting
    expression: Expression


def sample_photo_params(rng: dict[str, np.random.Generator], difficulty: float) -> PhotoParams:
    """Pose, light and expression of one photo.  Uniform draws come first, ``difficulty`` scales them."""
    d = float(np.clip(difficulty, 0.0, 1.0))
    pose_u = rng["pose"].uniform(-1, 1, 6)
    rotation = pose_u[:3] * np.array([5 + 20 * d, 15 + 45 * d, 3 + 12 * d])
    half_frame = tan_half_fov()
    translation = pose_u[3:] * np.array([half_frame * (0.03 + 0.05 * d)] * 2 + [0.02 + 0.04 * d])

    light_u = rng["light"].uniform(0, 1, 12)
    lx = (0.3 + 1.2 * d) * (2 * light_u[0] - 1)
    ly = (0.2 + 0.8 * d) * (2 * light_u[1] - 1) - 0.15  # light from above is the more common
    direction = np.array([lx, ly, -1.0])
    direction /= np.linalg.norm(direction)
    ambient = (0.45 - 0.3 * d) + light_u[2] * (0.2 + 0.3 * d)
    diffuse = 0.35 + light_u[3] * (0.2 + 0.45 * d)
    colour = 1 + (0.03 + 0.05 * d) * (2 * light_u[4:7] - 1)
    side_light = math.hypot(lx, ly + 0.15) > 0.35
    expr_u = rng["expression"].uniform(0, 1, 10)
    light = Lighting(
        ambient=float(ambient),
        diffuse=float(diffuse),
        direction=direction,
        colour=colour,
        specular=float(light_u[7] * (0.05 + 0.15 * d)),
        shininess=float(8 + 32 * light_u[8]),
        shadow_softness=float(0.5 + 1.5 * light_u[9]) if side_light else 0.0,
        ao_strength=float(0.5 + 0.5 * light_u[10]),
    )
    return PhotoParams(rotation, translation, light, _expression(expr_u, d))


def _expression(u: np.ndarray, d: float) -> Expression:
    """Mild expressions, each present with probability ``d`` and of size up to ``d``."""
    if d <= 0:
        return NEUTRAL

    def active(i):
        return float(u[i] < d)

    blink = float(u[6] < 0.1 * d) * u[7]
    squint = 0.3 * d * u[8] * active(4)
    return Expression(
        smile=active(0) * d * (u[1] * 1.3 - 0.3),
        jaw_open=active(2) * d * u[3] * 0.9,
        right_eye_close=min(1.0, blink + squint),
        left_eye_close=min(1.0, blink + squint),
        brow_raise=active(5) * d * (u[9] * 1.5 - 0.5),
    )
